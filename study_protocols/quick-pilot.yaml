# A short pilot for demos and tests: one block of two trials (CMA-ES-IG and
# CMA-ES) on the built-in synthetic 6-D domain (seeded points in the unit
# ball, no robot clips), 2-3 rankings per trial, a two-item questionnaire.
name: quick-pilot
title: Quick pilot (synthetic domain)
description: >-
  One block, two trials (cmaes-ig, cmaes) on synthetic-d6, min 2 / max 3
  rankings per trial. For trying the server and the front end in minutes.

consent:
  title: Pilot consent
  text: |
    This is a short pilot of the study software. The movements are synthetic
    points (no robot videos). Your rankings and answers are recorded under a
    random participant code.

instructions:
  title: What to do
  text: |
    Each round shows you three candidates. Drag them into the ranking row, the
    one you like least on the left and the one you like most on the right, and
    submit. After two rankings you may finish the round; it ends by itself
    after three.

optimizer:
  k: 3
  n_particles: 2000
  rationality: 10.0
  ess_threshold: 0.5   # resample-move, as the shipped study protocols (see their comment)
  mh_steps: 3

trials:
  min_iterations: 2
  max_iterations: 3

blocks:
  - name: pilot
    title: Pilot
    domain: synthetic-d6
    algorithms: [cmaes-ig, cmaes]
    variants:
      - name: happy
        prompt: Rank the candidates from the one that looks happiest to the one that looks least happy.
      - name: sad
        prompt: Rank the candidates from the one that looks saddest to the one that looks least sad.

questionnaire:
  title: About this round
  prompt: How much do you agree?
  scale:
    min: 0
    max: 8
    labels: {0: Strongly disagree, 8: Strongly agree}
  items:
    - {id: eou3, construct: EOU, text: I find the robot easy to teach.}
    - {id: ba2, construct: BA, text: The robot's behavior has changed over time because of my interaction with it.}

block_ranking:
  title: Compare the rounds
  prompt: Rank the two rounds from the one you liked most to the one you liked least.

completion:
  message: Thank you, the pilot is complete.
  code: PILOT-OK
