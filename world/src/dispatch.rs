//! The dispatch window of a multi-process step: how many neighbourhoods
//! are out (sent, not yet answered) at once.
//!
//! With N agent processes on a few cores, sending all N neighbourhoods at
//! once makes agent i's round trip include the wake-ups of every agent
//! before it (they queue for the cores). A window about the size of the
//! core count keeps each exchange close to a bare ping-pong, at the price of
//! a longer step when N is large. An exchange that is out for longer than
//! the budget gives up its place, so that a slow or dead agent does not hold
//! up the rest. The trajectory does not depend on the window: every
//! neighbourhood of a step is of the state at t_k.

use std::time::Duration;

/// An exchange out for longer than this no longer holds its place.
pub const SLOT_BUDGET: Duration = Duration::from_micros(500);

/// The realtime default window: a little more than this machine class's 2
/// cores (BENCHMARKS.md: 4 gave the lowest round trips at N = 10…100).
pub const REALTIME_WINDOW: usize = 4;

/// Beyond this many agents the realtime default is no window: one exchange
/// after another (a few at a time) no longer fits in a 10 ms period on 2
/// cores, and a missed deadline costs more than a longer round trip
/// (BENCHMARKS.md: N = 200 missed 1.5 % of torques with 4, 0.05 % with all).
pub const REALTIME_WINDOW_UP_TO: usize = 100;

/// The default window of a run of `agents` agents.
pub fn default_window(realtime: bool, agents: usize) -> Window {
    if realtime && agents <= REALTIME_WINDOW_UP_TO {
        Window::new(Some(REALTIME_WINDOW))
    } else {
        Window::new(None)
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Window {
    /// Places; `None`: no limit (everything goes out at once).
    pub size: Option<usize>,
    /// How long an unanswered exchange holds its place \[ns\].
    pub budget_ns: u64,
}

/// What the window allows now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Room {
    /// How many more neighbourhoods may go out now.
    pub free: usize,
    /// When a place frees by time (the earliest expiry of the exchanges
    /// holding one), if the window is full.
    pub frees_at: Option<u64>,
}

impl Window {
    pub fn new(size: Option<usize>) -> Self {
        Window {
            size: size.map(|s| s.max(1)),
            budget_ns: SLOT_BUDGET.as_nanos() as u64,
        }
    }

    /// The room left at time `now` \[ns\] when the unanswered exchanges went
    /// out at `sent` \[ns\].
    pub fn room(&self, now: u64, sent: impl IntoIterator<Item = u64>) -> Room {
        let Some(size) = self.size else {
            return Room {
                free: usize::MAX,
                frees_at: None,
            };
        };
        let mut holding = 0;
        let mut first_expiry = None::<u64>;
        for t in sent {
            let expiry = t.saturating_add(self.budget_ns);
            if now < expiry {
                holding += 1;
                first_expiry = Some(first_expiry.map_or(expiry, |e| e.min(expiry)));
            }
        }
        let free = size.saturating_sub(holding);
        Room {
            free,
            frees_at: if free == 0 { first_expiry } else { None },
        }
    }
}

impl std::fmt::Display for Window {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.size {
            None => write!(f, "all"),
            Some(s) => write!(f, "{s}"),
        }
    }
}

impl std::str::FromStr for Window {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "all" => Ok(Window::new(None)),
            _ => match s.parse::<usize>() {
                Ok(w) if w > 0 => Ok(Window::new(Some(w))),
                _ => Err(format!("`{s}`: a window is `all` or a count of 1 or more")),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const US: u64 = 1_000;

    #[test]
    fn no_limit_lets_everything_out() {
        let w = Window::new(None);
        let r = w.room(0, [0, 0, 0]);
        assert_eq!(r.free, usize::MAX);
        assert_eq!(r.frees_at, None);
    }

    #[test]
    fn a_full_window_frees_at_the_first_expiry() {
        let w = Window::new(Some(2));
        assert_eq!(w.room(10 * US, []).free, 2);
        assert_eq!(w.room(10 * US, [5 * US]).free, 1);
        let r = w.room(10 * US, [5 * US, 8 * US]);
        assert_eq!(r.free, 0);
        assert_eq!(r.frees_at, Some(505 * US));
        // past the first budget, its place is free again
        let r = w.room(506 * US, [5 * US, 8 * US]);
        assert_eq!((r.free, r.frees_at), (1, None));
        // and past both, both
        assert_eq!(w.room(509 * US, [5 * US, 8 * US]).free, 2);
    }

    #[test]
    fn a_window_is_at_least_one() {
        let w = Window::new(Some(0));
        assert_eq!(w.size, Some(1));
        assert_eq!(w.room(0, []).free, 1);
        assert_eq!(w.room(0, [0]).free, 0);
    }

    #[test]
    fn the_default_is_a_window_for_small_realtime_flocks_only() {
        assert_eq!(default_window(true, 10).size, Some(REALTIME_WINDOW));
        assert_eq!(default_window(true, REALTIME_WINDOW_UP_TO).size, Some(4));
        assert_eq!(default_window(true, REALTIME_WINDOW_UP_TO + 1).size, None);
        assert_eq!(default_window(false, 10).size, None);
    }

    #[test]
    fn windows_parse_and_print() {
        assert_eq!("all".parse::<Window>().unwrap().size, None);
        assert_eq!("3".parse::<Window>().unwrap().size, Some(3));
        assert!("0".parse::<Window>().is_err());
        assert!("two".parse::<Window>().is_err());
        assert_eq!("all".parse::<Window>().unwrap().to_string(), "all");
        assert_eq!("7".parse::<Window>().unwrap().to_string(), "7");
    }
}
