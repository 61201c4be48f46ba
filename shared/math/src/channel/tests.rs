use super::*;

fn cfg(dropout: Dropout, delay: Delay, missing: Missing, noise: Noise) -> Communication {
    Communication {
        seed: 7,
        dropout,
        delay,
        missing,
        noise,
    }
}

fn body(x: f64) -> Body {
    Body {
        p: [x, 2.0 * x],
        theta: 0.3,
        v: 0.5,
        omega: 0.2,
    }
}

/// A channel of two robots whose bodies at step s are `body(s)` and
/// `body(-s)`, recorded up to step `k`.
fn fed(c: &mut Channel, k: u64) {
    c.record(
        k,
        [body(k as f64), body(-(k as f64))].into_iter(),
        Some(body(100.0 + k as f64)),
    );
}

#[test]
fn draws_depend_on_every_part_of_the_counter_and_on_nothing_else() {
    let a = draw(1, 2, 3, Sender::Robot(4), Stream::Loss).next_u64();
    assert_eq!(a, draw(1, 2, 3, Sender::Robot(4), Stream::Loss).next_u64());
    for other in [
        draw(2, 2, 3, Sender::Robot(4), Stream::Loss),
        draw(1, 3, 3, Sender::Robot(4), Stream::Loss),
        draw(1, 2, 4, Sender::Robot(4), Stream::Loss),
        draw(1, 2, 3, Sender::Robot(3), Stream::Loss),
        draw(1, 2, 3, Sender::Leader, Stream::Loss),
        draw(1, 2, 3, Sender::Robot(4), Stream::Noise),
    ] {
        assert_ne!(a, other.clone().next_u64());
    }
    // (receiver, sender) is a directed pair
    assert_ne!(
        draw(1, 2, 3, Sender::Robot(4), Stream::Loss).next_u64(),
        draw(1, 2, 4, Sender::Robot(3), Stream::Loss).next_u64()
    );
}

#[test]
fn bernoulli_one_loses_everything_and_zero_nothing() {
    for missing in [Missing::Last, Missing::Extrapolate, Missing::Drop] {
        let c1 = cfg(
            Dropout::Bernoulli { p: 1.0 },
            Delay::default(),
            missing,
            Noise::default(),
        );
        let mut c = Channel::new(c1, 0.01, 0.05);
        let c0 = cfg(
            Dropout::Bernoulli { p: 0.0 },
            Delay::default(),
            missing,
            Noise::default(),
        );
        let mut z = Channel::new(c0, 0.01, 0.05);
        for k in 0..500 {
            fed(&mut c, k);
            fed(&mut z, k);
            assert_eq!(c.receive(k, 0, Sender::Robot(1)), None);
            assert_eq!(c.receive(k, 1, Sender::Leader), None);
            assert_eq!(z.receive(k, 0, Sender::Robot(1)), Some(body(-(k as f64))));
        }
    }
}

#[test]
fn bernoulli_loses_its_share() {
    let c0 = cfg(
        Dropout::Bernoulli { p: 0.3 },
        Delay::default(),
        Missing::Drop,
        Noise::default(),
    );
    let mut c = Channel::new(c0, 0.01, 0.0);
    let n = 100_000;
    let mut lost = 0;
    for k in 0..n {
        fed(&mut c, k);
        lost += c.receive(k, 0, Sender::Robot(1)).is_none() as u32;
    }
    let rate = lost as f64 / n as f64;
    assert!((rate - 0.3).abs() < 0.01, "{rate}");
}

#[test]
fn a_delayed_message_is_the_senders_state_d_steps_earlier() {
    let d = 5;
    let c0 = cfg(
        Dropout::None,
        Delay {
            steps: d,
            jitter: 0,
        },
        Missing::Last,
        Noise::default(),
    );
    let mut c = Channel::new(c0, 0.01, 0.0);
    for k in 0..40u64 {
        fed(&mut c, k);
        let sent = k.saturating_sub(d as u64) as f64; // the initial state before step 0
        assert_eq!(c.receive(k, 0, Sender::Robot(1)), Some(body(-sent)));
        assert_eq!(c.receive(k, 1, Sender::Robot(0)), Some(body(sent)));
        assert_eq!(c.receive(k, 0, Sender::Leader), Some(body(100.0 + sent)));
    }
}

#[test]
fn jitter_spreads_the_delay_uniformly_over_d_to_d_plus_j() {
    let (d, j) = (2u64, 3u64);
    let c0 = cfg(
        Dropout::None,
        Delay {
            steps: d as u32,
            jitter: j as u32,
        },
        Missing::Last,
        Noise::default(),
    );
    let mut c = Channel::new(c0, 0.01, 0.0);
    let mut seen = [0u32; 4];
    let n = 20_000u64;
    for k in 0..n {
        fed(&mut c, k);
        let got = c.receive(k, 1, Sender::Robot(0)).unwrap().p[0] as u64;
        if k >= d + j {
            let lag = k - got;
            assert!((d..=d + j).contains(&lag), "lag {lag} at {k}");
            seen[(lag - d) as usize] += 1;
        }
    }
    for s in seen {
        let share = s as f64 / (n - d - j) as f64;
        assert!((share - 0.25).abs() < 0.02, "{seen:?}");
    }
}

#[test]
fn gilbert_elliott_loses_its_stationary_share_in_bursts() {
    let ge = Dropout::GilbertElliott {
        p_good_to_bad: 0.05,
        p_bad_to_good: 0.2,
        loss_good: 0.01,
        loss_bad: 0.9,
    };
    let mean = ge.mean_loss();
    assert!((mean - (0.8 * 0.01 + 0.2 * 0.9)).abs() < 1e-12);
    let mut c = Channel::new(
        cfg(ge, Delay::default(), Missing::Drop, Noise::default()),
        0.01,
        0.0,
    );
    let n = 200_000u64;
    let (mut lost, mut both, mut prev) = (0u32, 0u32, false);
    for k in 0..n {
        fed(&mut c, k);
        let l = c.receive(k, 0, Sender::Robot(1)).is_none();
        lost += l as u32;
        both += (l && prev) as u32;
        prev = l;
    }
    let rate = lost as f64 / n as f64;
    assert!((rate - mean).abs() < 0.015, "{rate} vs {mean}");
    // bursts: a loss follows a loss far more often than the mean rate
    let after_loss = both as f64 / lost as f64;
    assert!(after_loss > 2.0 * mean, "P(loss | loss) = {after_loss}");
}

#[test]
fn the_n_step_chain_is_the_matrix_power() {
    let (a, b) = (0.1, 0.3);
    // [P(G), P(B)] after n steps from G, stepping the matrix
    let mut p = [1.0, 0.0];
    for n in 1..50u64 {
        p = [p[0] * (1.0 - a) + p[1] * b, p[0] * a + p[1] * (1.0 - b)];
        assert!((chain_bad_after(a, b, false, n) - p[1]).abs() < 1e-12);
    }
    assert_eq!(chain_bad_after(0.0, 0.0, true, 9), 1.0);
}

#[test]
fn noise_has_the_set_standard_deviations() {
    let s = Noise {
        position: 0.02,
        heading: 0.05,
        v: 0.01,
        omega: 0.1,
    };
    let mut c = Channel::new(
        cfg(Dropout::None, Delay::default(), Missing::Last, s),
        0.01,
        0.0,
    );
    let n = 40_000u64;
    let mut sum = [0.0; 5];
    let mut sq = [0.0; 5];
    for k in 0..n {
        fed(&mut c, k);
        let b = c.receive(k, 1, Sender::Robot(0)).unwrap();
        let t = body(k as f64);
        let e = [
            b.p[0] - t.p[0],
            b.p[1] - t.p[1],
            b.theta - t.theta,
            b.v - t.v,
            b.omega - t.omega,
        ];
        for q in 0..5 {
            sum[q] += e[q];
            sq[q] += e[q] * e[q];
        }
    }
    for (q, sigma) in [s.position, s.position, s.heading, s.v, s.omega]
        .into_iter()
        .enumerate()
    {
        let mean = sum[q] / n as f64;
        let std = (sq[q] / n as f64 - mean * mean).sqrt();
        assert!(
            (std / sigma - 1.0).abs() < 0.03,
            "quantity {q}: std {std} vs σ {sigma}"
        );
        assert!(mean.abs() < 0.03 * sigma, "quantity {q}: mean {mean}");
    }
}

#[test]
fn last_extrapolate_and_drop_fill_a_lost_message_as_documented() {
    let mk = |m| {
        Channel::new(
            cfg(
                Dropout::Bernoulli { p: 0.5 },
                Delay::default(),
                m,
                Noise::default(),
            ),
            0.01,
            0.05,
        )
    };
    let (mut last, mut ext, mut drop) = (
        mk(Missing::Last),
        mk(Missing::Extrapolate),
        mk(Missing::Drop),
    );
    let mut got_at: Option<(Body, u64)> = None;
    let mut checked = 0;
    for k in 0..200u64 {
        for c in [&mut last, &mut ext, &mut drop] {
            fed(c, k);
        }
        let (l, e, d) = (
            last.receive(k, 0, Sender::Robot(1)),
            ext.receive(k, 0, Sender::Robot(1)),
            drop.receive(k, 0, Sender::Robot(1)),
        );
        let truth = body(-(k as f64));
        if d == Some(truth) {
            // received: all three see the message (the same draws)
            assert_eq!((l, e), (d, d));
            got_at = Some((truth, k));
        } else {
            assert_eq!(d, None);
            match got_at {
                None => assert_eq!((l, e), (None, None)),
                Some((b, at)) => {
                    assert_eq!(l, Some(b));
                    assert_eq!(e, Some(extrapolate(&b, (k - at) as f64 * 0.01, 0.05)));
                    assert_ne!(e, l);
                    checked += 1;
                }
            }
        }
    }
    assert!(checked > 50, "{checked}");
}

#[test]
fn extrapolation_is_the_motion_at_constant_v_and_omega() {
    let (d, tau) = (0.05, 1.3);
    for omega in [0.7, -0.4, 0.0] {
        let b = Body {
            p: [1.0, -2.0],
            theta: 0.4,
            v: 0.8,
            omega,
        };
        // integrate ṗ of (4-7), θ̇ = ω, with small steps
        let (mut p, mut th) = (b.p, b.theta);
        let n = 200_000;
        let dt = tau / n as f64;
        for _ in 0..n {
            let mid = th + 0.5 * omega * dt;
            let q = Body { p, theta: mid, ..b }.com_velocity(d);
            p = [p[0] + q[0] * dt, p[1] + q[1] * dt];
            th += omega * dt;
        }
        let e = extrapolate(&b, tau, d);
        assert!(
            (e.p[0] - p[0]).abs() < 1e-9 && (e.p[1] - p[1]).abs() < 1e-9,
            "{e:?} vs {p:?}"
        );
        assert!((e.theta - th).abs() < 1e-9);
        assert_eq!((e.v, e.omega), (b.v, b.omega));
    }
}

#[test]
fn the_order_in_which_pairs_are_asked_does_not_matter() {
    let ge = Dropout::GilbertElliott {
        p_good_to_bad: 0.1,
        p_bad_to_good: 0.3,
        loss_good: 0.0,
        loss_bad: 1.0,
    };
    let noise = Noise {
        position: 0.1,
        heading: 0.1,
        v: 0.1,
        omega: 0.1,
    };
    let delay = Delay {
        steps: 1,
        jitter: 2,
    };
    let mut a = Channel::new(cfg(ge, delay, Missing::Extrapolate, noise), 0.01, 0.05);
    let mut b = a.clone();
    let pairs = [
        (0, Sender::Robot(1)),
        (1, Sender::Robot(0)),
        (0, Sender::Leader),
        (1, Sender::Leader),
    ];
    for k in 0..300u64 {
        fed(&mut a, k);
        fed(&mut b, k);
        let fa: Vec<_> = pairs.iter().map(|&(i, s)| a.receive(k, i, s)).collect();
        // b asks in reverse order, and skips every third step for one pair
        let mut fb: Vec<_> = pairs
            .iter()
            .rev()
            .map(|&(i, s)| {
                if k % 3 == 0 && i == 1 && s == Sender::Leader {
                    None
                } else {
                    b.receive(k, i, s)
                }
            })
            .collect();
        fb.reverse();
        for q in 0..3 {
            assert_eq!(fa[q], fb[q], "step {k} pair {q}");
        }
    }
}

#[test]
fn all_zero_is_inactive() {
    let z = cfg(
        Dropout::Bernoulli { p: 0.0 },
        Delay::default(),
        Missing::Drop,
        Noise::default(),
    );
    assert!(!z.active());
    assert!(cfg(
        Dropout::None,
        Delay {
            steps: 0,
            jitter: 1
        },
        Missing::Last,
        Noise::default()
    )
    .active());
    assert!(cfg(
        Dropout::None,
        Delay::default(),
        Missing::Last,
        Noise {
            v: 0.1,
            ..Noise::default()
        }
    )
    .active());
    let ge0 = Dropout::GilbertElliott {
        p_good_to_bad: 0.3,
        p_bad_to_good: 0.3,
        loss_good: 0.0,
        loss_bad: 0.0,
    };
    assert!(!cfg(ge0, Delay::default(), Missing::Last, Noise::default()).active());
}
