# How does success fall as the required rate rises? The paper's corridor experiment
# (levine-corner) with a_min from 0.3 to 0.6, hybrid and centralized, 10 trials per point.
# Every point is planned with seed 0 and trial i of every point meets the world of seed
# SeedSequence([0, i]), as `commsnav simulate levine-corner --seed 0` (common random numbers).
name: corner-amin
description: levine-corner with a_min 0.3, 0.4, 0.5 and 0.6, hybrid and centralized.
mission: levine-corner
parameters:
  flows.0.a_min: [0.3, 0.4, 0.5, 0.6]
systems: [hybrid, centralized]
trials: 10
seed: 0
