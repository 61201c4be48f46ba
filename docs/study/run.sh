#!/usr/bin/env bash
# The sweeps of docs/study.md, run from the repository's root:
#   cargo build --release -p flock-world && docs/study/run.sh
# Every CSV they write is the same on any machine and with any --threads.
set -euo pipefail
cd "$(dirname "$0")/../.."
W=${WORLD:-target/release/world}
S=scenarios
O=docs/study

# the study: SPEC decisions against the literal thesis, ZOH against continuous-time control
for c in 5 6 7; do
    $W sweep $S/thesis-ch$c.toml --seeds 1..500 --reading spec,literal \
        --set reading.sampling=zoh,continuous --out $O/ch$c --force
done

# what the step size does (SPEC decisions)
$W sweep $S/thesis-ch6.toml --seeds 1..500 --set step=0.01,0.005,0.0025 \
    --set reading.sampling=zoh,continuous --out $O/ch6-step --force
$W sweep $S/thesis-ch7.toml --seeds 1..500 --set step=0.01,0.005,0.0025 \
    --set reading.sampling=zoh,continuous --out $O/ch7-step --force
$W sweep $S/thesis-ch7.toml --seeds 1..150 --set step=0.0025,0.001,0.0005 \
    --set reading.sampling=zoh,continuous --out $O/ch7-step-fine --force

# slow consensus or none: a longer run
$W sweep $S/thesis-ch5.toml --seeds 1..500 --set duration=20,60 \
    --set reading.sampling=zoh,continuous --out $O/ch5-duration --force

# which part of the literal reading does what
for c in 5 6; do
    $W sweep $S/thesis-ch$c.toml --seeds 1..500 --set links.hysteresis=0.3,0 \
        --set apf.argument=euclidean,sigma --set reading.heading_wrap=true,false \
        --out $O/ch$c-literal-parts --force
done
$W sweep $S/thesis-ch7.toml --seeds 1..250 --set links.hysteresis=0.3,0 \
    --set apf.bound=sigma,metres --set reading.heading_wrap=true,false \
    --set reading.navigation_degree_factor=false,true --out $O/ch7-literal-parts --force
