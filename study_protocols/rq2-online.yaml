# The paper's four RQ2 domains ("Performance Across Representation Spaces") as
# an online user study: participants teach the lunar lander how to land, the
# car how to drive, the robot's face how to look and its voice how to sound.
# Each domain is one block of the three algorithms (order counterbalanced);
# the lander and the car are video clips, the face is drawn live in the
# browser by PyLips' own face code, the voices are WAV audio.
#
# Needs the four domain files: preflab domains build lunar-lander (driving,
# robot-face, robot-voice), with the rq2 extra installed (pyproject.toml).
# The paper evaluates these domains with simulated users; this protocol is
# PrefLab's, sized so that a session stays near 45 minutes (4 blocks x 3
# trials x 4-6 rankings). Replace the completion codes with your panel's.
name: rq2-online
title: Teaching an AI what you like
description: >-
  The RQ2 domains of the CMA-ES-IG paper as a user study: 4 blocks (Lunar
  Lander, Driving, robot face, robot voice) x 3 trials (CMA-ES-IG, CMA-ES,
  Infogain), k = 3 candidates per query, 4-6 rankings per trial, BA and EOU
  questionnaires after each trial, a forced ranking after each block.

consent:
  title: Consent to take part
  text: |
    In this study you will teach a computer what you like in four tasks: how a
    lunar lander lands, how a car drives, how a robot's face looks and how its
    voice sounds. You will watch short videos, look at faces and listen to
    voices, rank them, and answer a few questions. The study takes about 45
    minutes and needs sound.

    We record your rankings, which videos and voices you played, and your
    answers, together with their times. We do not record your name or any
    other information that identifies you; your data are stored under a
    random participant code.

    Taking part is voluntary. You may stop at any time by closing this page;
    data recorded until then may be kept unless you ask the research team to
    delete them.
  button_label: I agree to take part
  decline_label: I do not want to take part

instructions:
  title: How the study works
  text: |
    The study has four parts. Each part has three rounds.

    In every round you see three candidates: videos, faces or voices. Watch or
    listen to each one (as often as you like), then drag them into the ranking
    row, the one you like least on the left and the one you like most on the
    right, and submit. The computer uses your ranking to suggest new
    candidates, so they may change as you go.

    - Mark a candidate as your "Favorite" to keep it at hand for comparison;
      you can replace it at any time.
    - "View predicted best" shows the candidate the computer currently thinks
      you like most.
    - After a few rankings you may finish the round; a round ends by itself
      after six rankings.

    After each round you answer eight short questions, and after each part you
    compare its three rounds.
  button_label: Start

optimizer:
  k: 3
  n_particles: 10000
  rationality: 10.0
  sigma: 0.5
  n_samples: 200
  bounds: [-1.0, 1.0]
  ess_threshold: 0.0

trials:
  min_iterations: 4
  max_iterations: 6

counterbalancing:
  method: balanced_latin_square

blocks:
  - name: lander
    title: Landing on the moon
    description: A lunar lander comes down between two flags. Find the landing you like best.
    domain: lunar-lander
    algorithms: [cmaes-ig, cmaes, infogain]
    pairing: same_variant  # one task per domain: every trial asks the same question
    variants:
      - name: landing
        prompt: Rank the landings from the one you like most to the one you like least.
  - name: driving
    title: Driving on the highway
    description: The orange car drives beside a blue one. Find the driving you like best.
    domain: driving
    algorithms: [cmaes-ig, cmaes, infogain]
    pairing: same_variant  # one task per domain: every trial asks the same question
    variants:
      - name: driving
        prompt: Rank the drives of the orange car from the one you like most to the one you like least.
  - name: face
    title: A face for a robot
    description: A screen-based robot shows its face. Find the face you like best.
    domain: robot-face
    algorithms: [cmaes-ig, cmaes, infogain]
    pairing: same_variant  # one task per domain: every trial asks the same question
    variants:
      - name: face
        prompt: Rank the robot faces from the one you like most to the one you like least.
  - name: voice
    title: A voice for a robot
    description: A robot introduces itself. Find the voice you like best.
    domain: robot-voice
    algorithms: [cmaes-ig, cmaes, infogain]
    pairing: same_variant  # one task per domain: every trial asks the same question
    variants:
      - name: voice
        prompt: Rank the robot voices from the one you like most to the one you like least.

questionnaire:
  title: About this round
  prompt: How much do you agree with each statement about the round you just finished?
  scale:
    min: 0
    max: 8
    labels: {0: Strongly disagree, 4: Neither agree nor disagree, 8: Strongly agree}
  items:
    - {id: eou1, construct: EOU, text: Teaching the computer is clear and understandable.}
    - {id: eou2, construct: EOU, text: Teaching the computer does not require a lot of mental effort.}
    - {id: eou3, construct: EOU, text: I find the computer easy to teach.}
    - {id: eou4, construct: EOU, text: I find it easy to get the computer to do what I want it to do.}
    - {id: ba1, construct: BA, text: The computer has developed its skills over time because of my interaction with it.}
    - {id: ba2, construct: BA, text: The computer's behavior has changed over time because of my interaction with it.}
    - {id: ba3, construct: BA, text: The computer has become more competent over time because of my interaction with it.}
    - {id: ba4, construct: BA, text: The computer's intelligence has developed over time because of my interaction with it.}
    - {id: attention, attention_check: 2, text: "To show you are reading the statements, select 2 for this one."}

block_ranking:
  title: Compare the three rounds
  prompt: Rank the three rounds of this part from the one you would most like to use to the one you would least like to use.

entry:
  parameters: [PROLIFIC_PID, STUDY_ID, SESSION_ID]
  external_id: PROLIFIC_PID
  require_external_id: true

assignment:
  activity_timeout_minutes: 60
  resume_after_timeout: true

device_check:
  min_width: 1024
  min_height: 640
  pointer: [mouse]
  test_clip: true

viewing:
  require_full_view: true

quality:
  min_ranking_seconds: 5
  idle_gap_minutes: 10

completion:
  message: Thank you for taking part! You will be returned to Prolific.
  code: REPLACE-COMPLETED
  redirect_url: https://app.prolific.com/submissions/complete?cc={code}

outcomes:
  declined:
    code: REPLACE-NOCONSENT
    redirect_url: https://app.prolific.com/submissions/complete?cc={code}
  screened_out:
    message: Thank you for your interest. This study cannot go on in this session.
    code: REPLACE-SCREENED
    redirect_url: https://app.prolific.com/submissions/complete?cc={code}
  timed_out:
    code: REPLACE-TIMEDOUT
  no_places:
    message: This study has all the participants it needs. Thank you for your interest.
    code: REPLACE-NOPLACES
    redirect_url: https://app.prolific.com/submissions/complete?cc={code}
