# The user study of Dennler et al. (dennler2025-handover-gesture.yaml, on the
# JACO and Blossom clips) run online on a panel such as Prolific: participants
# arrive through the study's public link, a device screen checks that their
# browser plays the clips on a large enough screen, a comprehension check
# follows the instructions, one attention check sits in every questionnaire,
# every clip must be watched to the end before a ranking, and the paper's
# demographics (age, gender, ethnicity) are asked at the end. Each way a
# session can end has its Prolific code and redirect: replace the codes below
# with the ones Prolific gives your study (docs/prolific.md).
name: dennler2025-online
title: Teaching robots how you like them to move
description: >-
  Replication of the CMA-ES-IG user study (Dennler et al.): 2 blocks
  (physical handover, social gesture) x 3 trials (CMA-ES-IG, CMA-ES, Infogain),
  k = 3 candidates per query, 6-10 rankings per trial, BA and EOU
  questionnaires after each trial, a forced ranking after each block.

consent:
  title: Consent to take part
  text: |
    In this study you will teach a robot how you would like it to move. You
    will watch short videos of robot movements, rank them, and answer a few
    questions about each round. The study takes about 30 minutes.

    We record your rankings, which videos you played, and your answers,
    together with their times. We do not record your name or any other
    information that identifies you; your data are stored under a random
    participant code.

    Taking part is voluntary. You may stop at any time by closing this page;
    data recorded until then may be kept unless you ask the research team to
    delete them.
  button_label: I agree to take part
  decline_label: I do not want to take part

instructions:
  title: How the study works
  text: |
    The study has two parts, one with a robot arm handing you objects and one
    with a small social robot making expressive gestures. Each part has three
    rounds.

    In every round the robot shows you three movements. Play each one (as often
    as you like), then drag them into the ranking row, the one you like least on
    the left and the one you like most on the right, and submit. The robot uses your ranking to suggest new
    movements, so the movements may change as you go.

    - Mark a movement as your "Favorite" to keep it at hand for comparison; you
      can replace it at any time.
    - "View predicted best" shows the movement the robot currently thinks you
      like most.
    - After a few rankings you may finish the round; a round ends by itself
      after ten rankings.

    After each round you answer eight short questions, and after each part you
    compare its three rounds.
  button_label: Start

optimizer:
  k: 3               # three candidates per query (paper: K = 3 in the user study)
  n_particles: 2000  # belief particles (paper's study code: 10,000; see below)
  rationality: 10.0  # Plackett-Luce rationality beta (paper: 10)
  sigma: 0.5         # initial CMA-ES step size (paper's default)
  n_samples: 200     # CMA-ES-IG draws per query (paper: 200)
  bounds: [-1.0, 1.0]
  # Resample and move the particles (3 Metropolis-Hastings steps) whenever the
  # effective sample size halves. The paper's study code kept 10,000 particles
  # under plain importance weighting, whose weights end up on a few dozen of
  # them; 2,000 moved particles estimate omega as well (100 simulated users,
  # 30 rankings, d = 4 and 6: alignment AUC within 0.002 of it for CMA-ES-IG
  # and CMA-ES, and 0.026 better for Infogain at d = 6; benchmarks/results/
  # belief.md) at a fraction of the cost per ranking (benchmarks/results/
  # overhead.md).
  ess_threshold: 0.5
  mh_steps: 3

trials:
  min_iterations: 6
  max_iterations: 10

counterbalancing:
  method: balanced_latin_square

blocks:
  - name: physical
    title: Handing over objects
    description: A robot arm hands you an object. Find the handover you like best.
    domain: jaco-handover      # built by `preflab robots build` into var/domains
    algorithms: [cmaes-ig, cmaes, infogain]
    variants:
      - name: marker
        prompt: The robot hands you a marker. Rank the handovers from the one you like most to the one you like least.
      - name: cup
        prompt: The robot hands you a cup. Rank the handovers from the one you like most to the one you like least.
      - name: spoon
        prompt: The robot hands you a spoon. Rank the handovers from the one you like most to the one you like least.
  - name: social
    title: Expressive gestures
    description: A small robot shows how it feels through a gesture. Find the gesture that expresses it best for you.
    domain: blossom-gesture    # built by `preflab robots build` into var/domains
    algorithms: [cmaes-ig, cmaes, infogain]
    variants:
      - name: happy
        prompt: The robot is happy. Rank the gestures from the one that shows it best to the one that shows it worst.
      - name: sad
        prompt: The robot is sad. Rank the gestures from the one that shows it best to the one that shows it worst.
      - name: angry
        prompt: The robot is angry. Rank the gestures from the one that shows it best to the one that shows it worst.

# The paper's items (appendix table "Likert scale items for our two metrics"):
# Perceived Ease of Use (Venkatesh & Davis 2000) and Perceived Behavioral
# Adaptation (Lee et al. 2005). The main text reports a 9-point scale 0-8
# (0 = strongly disagree, 8 = strongly agree); the appendix table says 7-point
# 1-7. This protocol follows the main text; edit `scale` for the other.
questionnaire:
  title: About this round
  prompt: How much do you agree with each statement about the round you just finished?
  scale:
    min: 0
    max: 8
    labels: {0: Strongly disagree, 4: Neither agree nor disagree, 8: Strongly agree}
  items:
    - {id: eou1, construct: EOU, text: Teaching the robot is clear and understandable.}
    - {id: eou2, construct: EOU, text: Teaching the robot does not require a lot of mental effort.}
    - {id: eou3, construct: EOU, text: I find the robot easy to teach.}
    - {id: eou4, construct: EOU, text: I find it easy to get the robot to do what I want it to do.}
    - {id: ba1, construct: BA, text: The robot has developed its skills over time because of my interaction with it.}
    - {id: ba2, construct: BA, text: The robot's behavior has changed over time because of my interaction with it.}
    - {id: ba3, construct: BA, text: The robot has become more competent over time because of my interaction with it.}
    - {id: ba4, construct: BA, text: The robot's intelligence has developed over time because of my interaction with it.}
    - {id: attention, attention_check: 2, text: "To show you are reading the statements, select 2 for this one."}

block_ranking:
  title: Compare the three rounds
  prompt: Rank the three rounds of this part from the one you would most like to use to the one you would least like to use.

entry:
  # Prolific appends these to the study URL; PROLIFIC_PID identifies the person,
  # so a second visit with it resumes their session instead of starting another.
  parameters: [PROLIFIC_PID, STUDY_ID, SESSION_ID]
  external_id: PROLIFIC_PID
  require_external_id: true

assignment:
  # Someone who does nothing for 45 minutes stops holding a place in the balance
  # of conditions (Prolific's maximum time for a 30-minute study is longer; people
  # who come back within it may go on).
  activity_timeout_minutes: 45
  resume_after_timeout: true

device_check:
  min_width: 1024
  min_height: 640
  pointer: [mouse]
  test_clip: true

comprehension:
  title: Before you start
  prompt: Three questions about the instructions (you may read them again below).
  max_attempts: 2
  questions:
    - id: order
      text: Where do you put the movement you like most?
      options: [In the leftmost box of the ranking row, In the rightmost box of the ranking row]
      correct: In the rightmost box of the ranking row
    - id: favorite
      text: What is the Favorite box for?
      options: [Keeping a movement to compare with later ones, Ending the round]
      correct: Keeping a movement to compare with later ones
    - id: change
      text: What happens after you submit a ranking?
      options: [The robot suggests new movements based on it, The same movements are shown again]
      correct: The robot suggests new movements based on it

viewing:
  require_full_view: true

survey:
  title: About you
  prompt: The paper this study replicates reports these; every question may be skipped with "Prefer not to say".
  when: after_trials
  items:
    - {id: age, kind: number, text: "How old are you?", min: 18, max: 100}
    - id: gender
      kind: single
      text: What is your gender?
      options: [Woman, Man, Non-binary, Another gender]
    - id: ethnicity
      kind: multiple
      text: Which of these describe you? (choose all that apply)
      options: [Asian, Black, Hispanic or Latino, Middle Eastern or North African, Native American or Alaska Native, Pacific Islander, White, Another]
    - id: comments
      kind: text
      text: Anything you would like to tell us about the study?
      max_length: 1000
      required: false
      prefer_not_to_say: false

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
