#!/usr/bin/env bash
# The sweeps of docs/study.md, run from the repository's root:
#   cargo build --release -p flock-world && docs/study/run.sh
# Every CSV they write is the same on any machine and with any --threads.
set -euo pipefail
cd "$(dirname "$0")/../.."
W=${WORLD:-target/release/world}
S=scenarios
O=docs/study

T=${THREADS:+--threads $THREADS}

# the study: SPEC decisions against the literal thesis, with and without the
# sampled-data safeguard (safeguard.enabled = false: the law before it, the
# previous defaults), ZOH against continuous-time control
for c in 5 6 7; do
    $W sweep $S/thesis-ch$c.toml --seeds 1..500 --reading spec,literal \
        --set safeguard.enabled=true,false \
        --set reading.sampling=zoh,continuous --out $O/ch$c --force $T
done

# seeds the study does not use, the shipped files as they are (the defaults)
for c in 5 6 7; do
    $W sweep $S/thesis-ch$c.toml --seeds 1001..1500 --out $O/holdout-ch$c --force $T
done

# which part of the safeguard does what
for c in 5 6 7; do
    $W sweep $S/thesis-ch$c.toml --seeds 1..500 --set safeguard.max_acceleration=0,3000 \
        --set safeguard.max_speed=0,10 --set safeguard.max_yaw_rate=0,30 \
        --out $O/ch$c-safeguard-parts --force $T
done
# the clamp's level, and the mechanisms tried and not taken (repulsive-only
# β-agents, a cap on the consensus step gain)
for c in 5 6 7; do
    $W sweep $S/thesis-ch$c.toml --seeds 1..500 \
        --set safeguard.max_acceleration=300,1000,3000,10000 \
        --out $O/ch$c-clamp --force $T
done
$W sweep $S/thesis-ch7.toml --seeds 1..500 --set safeguard.beta=potential,repulsive \
    --set safeguard.consensus_step_gain=0,1 --out $O/ch7-alternatives --force $T

# the look-ahead potential (on by default, on lone links): what it does, on
# which links, and on held-out seeds
for c in 5 6 7; do
    $W sweep $S/thesis-ch$c.toml --seeds 1..500 --set safeguard.lookahead_margin=0,0.001 \
        --set safeguard.lookahead_links=all,lone --out $O/ch$c-lookahead --force $T
done
$W sweep $S/thesis-ch7.toml --seeds 1001..1500 --set safeguard.lookahead_margin=0,0.001 \
    --set safeguard.lookahead_links=all,lone --out $O/holdout-ch7-lookahead --force $T

# the sweeps below study the thesis's law itself: without the safeguard
NO_SG="--set safeguard.enabled=false"

# what the step size does (SPEC decisions)
$W sweep $S/thesis-ch6.toml --seeds 1..500 --set step=0.01,0.005,0.0025 \
    --set reading.sampling=zoh,continuous $NO_SG --out $O/ch6-step --force $T
$W sweep $S/thesis-ch7.toml --seeds 1..500 --set step=0.01,0.005,0.0025 \
    --set reading.sampling=zoh,continuous $NO_SG --out $O/ch7-step --force $T
$W sweep $S/thesis-ch7.toml --seeds 1..150 --set step=0.0025,0.001,0.0005 \
    --set reading.sampling=zoh,continuous $NO_SG --out $O/ch7-step-fine --force $T

# slow consensus or none: a longer run
$W sweep $S/thesis-ch5.toml --seeds 1..500 --set duration=20,60 \
    --set reading.sampling=zoh,continuous $NO_SG --out $O/ch5-duration --force $T

# which part of the literal reading does what
for c in 5 6; do
    $W sweep $S/thesis-ch$c.toml --seeds 1..500 --set links.hysteresis=0.3,0 \
        --set apf.argument=euclidean,sigma --set reading.heading_wrap=true,false \
        $NO_SG --out $O/ch$c-literal-parts --force $T
done
$W sweep $S/thesis-ch7.toml --seeds 1..250 --set links.hysteresis=0.3,0 \
    --set apf.bound=sigma,metres --set reading.heading_wrap=true,false \
    --set reading.navigation_degree_factor=false,true $NO_SG \
    --out $O/ch7-literal-parts --force $T

# issue 18, communication (docs/model.md §11), with the shipped defaults (the
# safeguard on): Bernoulli dropout with each way of filling a lost message,
# delay, sensing noise on the positions, bursts against independent losses
for c in 5 6 7; do
    $W sweep $S/thesis-ch$c.toml --seeds 1..100 \
        --set communication.dropout.p=0,0.01,0.02,0.05,0.1,0.2,0.3,0.4,0.5 \
        --set communication.missing=last,extrapolate,drop --out $O/dropout-ch$c --force $T
    $W sweep $S/thesis-ch$c.toml --seeds 1..100 \
        --set communication.delay.steps=0,1,2,3,5,7,10 --out $O/delay-ch$c --force $T
    $W sweep $S/thesis-ch$c.toml --seeds 1..100 \
        --set communication.noise.position=0,0.001,0.003,0.01,0.03,0.1 --out $O/noise-ch$c --force $T
done
# bursts (Gilbert–Elliott, loss_good = 0, loss_bad = 1): mean burst 1/p_bad_to_good
# = 2, 10, 50 steps; the diagonal of the grid loses 20 % as p = 0.2 does
# (a chain needs both keys in every file the sweep checks: the base file has them)
for c in 5 6 7; do
    B=$(mktemp --suffix=.toml)
    cat $S/thesis-ch$c.toml - > $B <<'EOF'

[communication]
missing = "extrapolate"
[communication.dropout]
p_good_to_bad = 0.125
p_bad_to_good = 0.5
EOF
    $W sweep $B --seeds 1..100 \
        --set communication.dropout.p_bad_to_good=0.5,0.1,0.02 \
        --set communication.dropout.p_good_to_bad=0.125,0.025,0.005 --out $O/bursts-ch$c --force $T
    rm -f $B
done
# the figures of those sweeps (world plot; docs/study/comm-figures/)
F=$O/comm-figures
for c in 5 6 7; do
    $W plot $O/dropout-ch$c --x communication.dropout.p --series communication.missing \
        --criteria success --out $F/dropout-ch$c
done
$W plot --compare $O/dropout-ch5 $O/dropout-ch6 $O/dropout-ch7 --x communication.dropout.p \
    --where communication.missing=last --criterion success --out $F/dropout
$W plot --compare $O/delay-ch5 $O/delay-ch6 $O/delay-ch7 --x communication.delay.steps \
    --criterion success,consensus,connectivity_kept,no_collision --out $F/delay
$W plot --compare $O/noise-ch5 $O/noise-ch6 $O/noise-ch7 --x communication.noise.position \
    --criterion success --out $F/noise
for c in 5 6 7; do
    $W plot $O/bursts-ch$c --x communication.dropout.p_good_to_bad \
        --series communication.dropout.p_bad_to_good --criteria success,no_collision --out $F/bursts-ch$c
done
# several and moving obstacles (issue 18): ch. 7's obstacle coming head-on
# at v, or circling beside the leader's path at 2ω m/s; the shipped defaults
$W sweep $S/ch7-oncoming-obstacle.toml --seeds 1..100 \
    --set 'obstacles[0].path.v=0,0.5,1,2,3,4,6,8,12' --out $O/obst-oncoming-ch7 --force $T
$W sweep $S/ch7-circling-obstacle.toml --seeds 1..100 \
    --set 'obstacles[0].path.omega=0,0.25,0.5,1,1.5,2,3,4,6' --out $O/obst-circling-ch7 --force $T
$W sweep $S/moving-obstacles.toml --seeds 1..100 --out $O/obst-three-ch7 --force $T
for d in obst-oncoming-ch7 obst-circling-ch7; do
    $W plot $O/$d --criteria completed,connectivity_kept,no_collision
done

# unlike robots (docs/model.md §10): the controllers' relative model error,
# and bounded disturbances (force along the heading; yaw torque) of each kind
for c in 5 6 7; do
    $W sweep $S/thesis-ch$c.toml --seeds 1..100 \
        --set mismatch.relative=0,0.05,0.1,0.15,0.2,0.25,0.3,0.5,0.7,0.9 \
        --out $O/mismatch-ch$c --force $T
    $W sweep $S/thesis-ch$c.toml --seeds 1..100 \
        --set disturbance.kind=constant,random_walk,sinusoid \
        --set disturbance.force=0,1,3,10,30,100,300 --out $O/disturbance-force-ch$c --force $T
    $W sweep $S/thesis-ch$c.toml --seeds 1..100 \
        --set disturbance.kind=constant,random_walk,sinusoid \
        --set disturbance.torque=0,0.1,0.3,1,3,10,30 --out $O/disturbance-torque-ch$c --force $T
done

# their figures (world plot): the three chapters on one figure per criterion;
# per chapter, the three kinds of disturbance
$W plot --compare $O/mismatch-ch5 $O/mismatch-ch6 $O/mismatch-ch7 --x mismatch.relative \
    --criteria success,connectivity_kept,consensus,diverged --out $O/mismatch-figures
for q in force torque; do
    $W plot --compare $O/disturbance-$q-ch5 $O/disturbance-$q-ch6 $O/disturbance-$q-ch7 \
        --x disturbance.$q --where disturbance.kind=random_walk \
        --criteria success,connectivity_kept,no_collision,consensus \
        --out $O/disturbance-$q-figures
    for c in 5 6 7; do
        $W plot $O/disturbance-$q-ch$c --x disturbance.$q --series disturbance.kind \
            --criteria consensus,connectivity_kept
    done
done
