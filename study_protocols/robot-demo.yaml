# The demo of `make serve`: a short study on the two robots, with clips. Two
# trials, each a block of its own (the JACO arm handing over a cup, the
# Blossom robot gesturing happiness; the block order is counterbalanced),
# CMA-ES-IG, 2-3 rankings each, one question after each trial. It needs the robot domain files (`make serve`
# builds them: `preflab robots build --domain all`); without them the demo is
# quick-pilot.yaml on a synthetic domain.
name: robot-demo
title: Teach two robots how you like them to move
description: >-
  Two trials with clips: the JACO arm's handover (jaco-handover, variant cup)
  and the Blossom robot's happy gesture (blossom-gesture, variant happy),
  CMA-ES-IG, min 2 / max 3 rankings per trial. For trying PrefLab in minutes.

consent:
  title: Demo consent
  text: |
    This is a short demo of the study software. You will watch short clips of
    two robots and rank them. Your rankings and answers are recorded under a
    random participant code.

instructions:
  title: What to do
  text: |
    There are two rounds: a robot arm handing you a cup, and a small robot
    showing that it is happy.

    Each query shows three movements. Play each one, then drag them into the
    ranking row, the one you like least on the left and the one you like most
    on the right, and submit. After two rankings you may finish the round; it
    ends by itself after three.

optimizer:
  k: 3
  n_particles: 10000
  rationality: 10.0
  ess_threshold: 0.0   # plain importance weighting, as in the paper's study code

trials:
  min_iterations: 2
  max_iterations: 3

blocks:
  - name: physical
    title: Handing over a cup
    domain: jaco-handover
    algorithms: [cmaes-ig]
    variants:
      - name: cup
        prompt: The robot hands you a cup. Rank the handovers from the one you like most to the one you like least.
  - name: social
    title: A happy gesture
    domain: blossom-gesture
    algorithms: [cmaes-ig]
    variants:
      - name: happy
        prompt: The robot is happy. Rank the gestures from the one that shows it best to the one that shows it worst.

questionnaire:
  title: About this round
  prompt: How much do you agree?
  scale:
    min: 0
    max: 8
    labels: {0: Strongly disagree, 8: Strongly agree}
  items:
    - {id: eou3, construct: EOU, text: I find the robot easy to teach.}

completion:
  message: Thank you, the demo is complete.
  code: DEMO-OK
