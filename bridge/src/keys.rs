//! The Zenoh key expressions of a run, all under `flock/<run>/`, in one
//! place:
//!
//! | key | what | from → to |
//! |---|---|---|
//! | `flock/<run>/world` | the run's description (a query) | world side → remote |
//! | `flock/<run>/bridge/world` | liveliness: the world-side bridge is up | world side |
//! | `flock/<run>/end` | the run is over | world side → remote |
//! | `flock/<run>/agent/<id>/<zid>` | liveliness: robot `id` has a controller behind the bridge `zid` | remote |
//! | `flock/<run>/nbhd/<id>` | robot `id`'s neighbourhoods | world side → remote |
//! | `flock/<run>/torque/<id>/<zid>` | its torques, hellos and "gone" | remote → world side |
//! | `flock/<run>/leader/<zid>` | liveliness: the leader process is behind the bridge `zid` | remote |
//! | `flock/<run>/leader-request` | the world's requests to the leader | world side → remote |
//! | `flock/<run>/leader-state/<zid>` | the leader's states, hello and "gone" | remote → world side |

use flock_transport::RunName;

pub fn world(run: &RunName) -> String {
    format!("flock/{run}/world")
}

pub fn world_bridge(run: &RunName) -> String {
    format!("flock/{run}/bridge/world")
}

pub fn end(run: &RunName) -> String {
    format!("flock/{run}/end")
}

pub fn agent(run: &RunName, id: u32, zid: &str) -> String {
    format!("flock/{run}/agent/{id}/{zid}")
}

pub fn agents(run: &RunName) -> String {
    format!("flock/{run}/agent/*/*")
}

pub fn nbhd(run: &RunName, id: u32) -> String {
    format!("flock/{run}/nbhd/{id}")
}

pub fn nbhds(run: &RunName) -> String {
    format!("flock/{run}/nbhd/*")
}

pub fn torque(run: &RunName, id: u32, zid: &str) -> String {
    format!("flock/{run}/torque/{id}/{zid}")
}

pub fn torques(run: &RunName) -> String {
    format!("flock/{run}/torque/*/*")
}

pub fn leader(run: &RunName, zid: &str) -> String {
    format!("flock/{run}/leader/{zid}")
}

pub fn leaders(run: &RunName) -> String {
    format!("flock/{run}/leader/*")
}

pub fn leader_request(run: &RunName) -> String {
    format!("flock/{run}/leader-request")
}

pub fn leader_state(run: &RunName, zid: &str) -> String {
    format!("flock/{run}/leader-state/{zid}")
}

pub fn leader_states(run: &RunName) -> String {
    format!("flock/{run}/leader-state/*")
}

/// The bridge's zid at the end of a leader key (`…/leader/<zid>`,
/// `…/leader-state/<zid>`).
pub fn zid_of(key: &str) -> Option<&str> {
    key.rsplit_once('/')
        .map(|(_, z)| z)
        .filter(|z| !z.is_empty())
}

/// The robot id (and the bridge's zid, when the key has one) of a key of
/// the kinds above: `flock/<run>/<kind>/<id>[/<zid>]`.
pub fn id_of(key: &str) -> Option<(u32, Option<&str>)> {
    let mut parts = key.splitn(5, '/');
    let (_, _, _) = (parts.next()?, parts.next()?, parts.next()?);
    let id = parts.next()?.parse().ok()?;
    Some((id, parts.next()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_carry_the_run_the_id_and_the_bridge() {
        let r = RunName::new("r-1").unwrap();
        assert_eq!(agent(&r, 7, "abc"), "flock/r-1/agent/7/abc");
        assert_eq!(id_of(&agent(&r, 7, "abc")), Some((7, Some("abc"))));
        assert_eq!(id_of(&nbhd(&r, 12)), Some((12, None)));
        assert_eq!(id_of(&torque(&r, 3, "z9")), Some((3, Some("z9"))));
        assert_eq!(id_of("flock/r-1/nbhd/x"), None);
        assert_eq!(id_of("flock/r-1"), None);
        assert_eq!(zid_of(&leader(&r, "q7")), Some("q7"));
        assert_eq!(zid_of(&leader_state(&r, "q7")), Some("q7"));
        assert_eq!(id_of(&leader(&r, "q7")), None, "not a robot's key");
    }
}
