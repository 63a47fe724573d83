"""VLTSafe: ReachAvoidDDPG with the masked object-centric transformer (the paper's method).

Actor and critic are independent transformers over one token per body (end-effector, both
boxes, clutter). The stack attends to the k = 3 clutter objects nearest the end-effector, minus
those observed as ``any_contact``; objects see only the stack and themselves (docs/reference.md §7.3).
Network: :mod:`vltsafe_bench.policies.transformer`; algorithm: :mod:`vltsafe_bench.algos.ddpg`.

Presets (``TrainConfig`` defaults are the paper's recipe, so each preset states what it changes):

- ``paper``: docs/reference.md §6 / App. Table 2 (batch 200, AdamW 1e-4, 3 M steps, 50 updates every 50
  steps). On this project's 2-core CPU one update costs 0.2-0.6 s, so 3 M updates take about a
  week: run it on a GPU (``device="auto"`` picks one).
- ``cpu``: demonstration-seeded, about two hours on this project's 2-core CPU. The paper's
  networks (embedding 128, feed-forward 256) with an actor head of 4 candidate actions
  (:mod:`vltsafe_bench.policies.modes`: the planner's choices, left or right, over or round, are
  cloned as choices, not averaged), batch 64,
  one update per 2 env steps, 15 k env steps (7.5 k updates), and the demonstration recipe
  ``vltsafe_bench.training.config.DEMO_SEEDED``, whose docstring gives each value and why:

  1. 1 500 episodes of the privileged planner with half lag feedback (smoother actions than
     the ``planner`` method's, so easier to clone) and wider margins (room for a learner's
     errors) on training-range seeds, collected into
     ``<out>/demonstrations/`` on two worker processes, and its first step from 20 000 more
     reset states (the openings, ``<out>/openings/``), where the pull-out direction is decided;
  2. behaviour cloning of the successful episodes and the openings (20 k steps at batch 256, lr 3e-4), then 12
     relabelling rounds (the actor rolls 200 training-range scenes, the planner labels every
     state where it has a plan, 1 500 cloning steps on a quarter demonstrations, three quarters
     labelled rollouts: ``dagger_demo_share=0.25``, the other methods' ``cpu`` presets keep
     half and half), then the critic pre-trained with the reach-avoid backup under that actor
     (3 k steps); the replay buffer (250 k) keeps the labelled rollouts for the RL phase;
  3. DDPG with a quarter of every batch from the demonstrations, every visited state labelled
     with the demonstrator's action and the cloning error of all labelled rows in the actor's
     loss (DAgger-style, next to a Q term normalised as in TD3+BC), a small penalty on the
     actor's pre-tanh outputs against saturation, no random-action phase (the cloned actor
     explores, with the usual 0.1 noise), and the paper's learning rate 1e-4 decaying to 1e-5;
  4. a check of 100 training-range episodes right after pre-training and every 15 k steps;
     ``best.zip`` is the best check.

  In the notes below "this recipe" is ``cpu-763ffd``, the preset's recipe until 2026-12-24 (the
  last note gives the one since).

  The RL phase is 15 k env steps (it was 60 k, then 30 k): in the six seed-0 runs of the three
  recipes before its checks never rose more than a few points above the one after pre-training
  (``cpu-a5f120``: AllFragileConst-N6 55 %, then 41 % and 39 % at 15 k and 30 k steps;
  RandomConst-N6 61 %, then 56 % and 63 %), and 30 k steps cost 20-25 minutes.

  The transformer is the paper's width again (it was half as wide, 64 / 128): cloned afresh for
  10 k steps on the demonstrations and the labelled rollouts of the ``cpu-a5f120``
  AllFragileConst-N6 run, the wider actor solved 34 of 100 training-range checks against 26 (one
  seed each, so within the noise of 100 episodes), at a cloning loss of 0.189 against 0.199; a
  cloning step at batch 256 costs about 2.3x as much (61 against 26 ms on one core).

  Both networks see every token with its offset from the bottom box and its per-axis gap to it
  appended (``TransformerConfig(box_relative=True)``,
  :func:`vltsafe_bench.policies.transformer.box_relative_features`; not in the paper). Cloned
  afresh on the demonstrations, openings and labelled rollouts of the ``cpu-6bdbc4``
  AllFragileConst-N6 run (``scripts/clone_offline.py``), the actor with them solved 100 and 119
  of 200 training-range scenes after 2 000 and 4 000 steps, against 29 and 26 without (cloning
  loss 0.156 against 0.184 at 4 000), and more than that run's own relabelled actor (109). With
  them the two seed-0 runs of this preset scored 81.5 % (AllFragileConst-N6) and 70.0 %
  (RandomConst-N6) on the published seeds, from 58.5 % and 60.5 % (README, Status).
  Where that RandomConst-N6 actor still fails (``scripts/diagnose_failures.py``, 100
  training-range scenes from seed 700 000): it solves 78 of them, its demonstrator 94; of its 19
  object failures 14 come with the box lifted, 11 of those after step 90.
  Re-rolling the scenes a round failed did not close that gap (``dagger_retry_share=0.5``: up to
  half of each round re-rolls the previous round's failed fresh scenes; recipe ``cpu-0a09b6``, not
  adopted; records in ``results/experiments/``). Its seed-0 runs (both domains side by side,
  2026-12-21) began as this recipe's did (the same outcome rate and labelled states in their first
  round), and after pre-training their actors solved 156 (AllFragileConst-N6) and 148
  (RandomConst-N6) of 200 training-range scenes (seeds 780 000 + i) against this recipe's 151 and
  155, measured the same way right after them (152 and 154 in an earlier measurement that day, of
  the same checkpoints on the same scenes). Their checks were 75 % and 77 % after pre-training,
  against 72 % and 80 %. A retried scene succeeded in 40 % and 37 % of its second rollouts
  (18-52 % a round; the actor one round further on), so many failures are not fixed to a scene; the fresh
  rollouts' success rose no faster than without retries (80 % and 77 % in the last round, against
  77.5 % and 76 %). Those runs took 126.5 and 137.8 min with the cached datasets' recorded
  collection counted: 35 min of cloning against 27, and 4.1 min a round against 3-3.6, on a busier
  VM. How close to the edge such an actor runs: with Gaussian noise of std 0.05 on its actions
  (the rounds' noise), this recipe's seed-0 RandomConst-N6 actor solved 147 and 152 of those 200
  scenes (two noise seeds) against 155 without, and 20 and 25 of the scenes turned between success
  and failure (``python scripts/check_scenes.py --env VLTSafe/RandomConst-N6-v0 <its best.zip>
  --noise 0.05``; the same script gave the other counts of 200 scenes above, 152 and 154
  excepted).
  Twice that noise in the rounds' rollouts did not make the actor hold up better
  (``dagger_noise=0.1``, recipe ``cpu-86dfa1``, not adopted; records in ``results/experiments/``).
  Its seed-0 runs (both domains side by side, 2026-12-21/22) rolled out about as well under the
  larger noise (first round 55 % AllFragileConst-N6 and 47 % RandomConst-N6, the last 75.5 % and
  75 %), but after pre-training their actors solved 140 and 140 of the 200 training-range scenes
  against this recipe's 151 and 155 (measured in the same calls; AllFragileConst-N6 46 timeouts
  against 29; their checks 72 % and 75 % after pre-training, against 72 % and 80 %). This
  recipe's (``cpu-763ffd``) seed-1 and seed-2 RandomConst-N6 actors solved 155 and 149 of those
  scenes, so recipes a few scenes apart are within one recipe's spread over seeds. Where the
  seed-0 RandomConst-N6 actor fails on 100 of them (``scripts/diagnose_failures.py --first
  780000``): 79 solved, 16 object failures, 11 of them with the box lifted, 7 of those on the tall
  red mug (top 0.139 m). In 5 of those 7 the box's lowest point was 6-9 mm above the mug's top
  and its footprint 0-13 mm from the mug's in the step before (the lines of that script), where
  the demonstrator passes 3 cm over the objects it lifts the box over; the box also tilts in the
  gripper (in the scene of seed 780 000 its observed vertical half-extent grew to 0.064 m, 0.03 m
  flat).
  A demonstrator that passes 5 cm over them did not close that gap (``cruise_margin`` 0.05 in
  ``demo_options``, recipe ``cpu-500d59``, not adopted; records in ``results/experiments/``). Its
  demonstrations lost nothing (1 250 and 1 319 successes of the 1 500 episodes, against 1 244 and
  1 321), but its seed-0 actors after pre-training (both domains side by side, 2026-12-22) solved
  141 (AllFragileConst-N6) and 155 (RandomConst-N6) of the 200 training-range scenes against this
  recipe's 152 and 154 in the same calls (checks 73 % and 77 % after pre-training, against 72 %
  and 80 %; the first rounds' rollouts 49 % and 53.5 %, against 56.5 % and 60.5 %). Its
  RandomConst-N6 actor still failed with the box lifted in 11 of the first 100 of those scenes,
  now mostly on other objects (the blue mug 4, the red mug 2), and again with the box's lowest
  point 5-9 mm above the object's top in the step before: the learner's box skims the objects
  whatever height the demonstrator keeps over them.
  Training the candidates' scores harder did not help either (``mode_choice_weight=1.0``, ten
  times the scores' cross-entropy in the cloning loss, recipe ``cpu-912033``, not adopted; records
  in ``results/experiments/``). Its seed-0 runs (both domains side by side from scratch,
  2026-12-23, on a slower VM: openings 11 min and the 20 k cloning steps 42 min, against 6.5 and
  27) rolled out worse from the first relabelling round on: 40.5, 39 and 49 % in the first three
  rounds in AllFragileConst-N6 (this recipe: 56.5, 60.5 and 63.5 %; that run was stopped there),
  32.5 % then 50-73.5 % in RandomConst-N6 (60.5 %, then 59-77.5 %). After pre-training (at 138 min)
  its RandomConst-N6 actor solved 147 of the 200 training-range scenes against this recipe's 154
  (41 object failures against 32; its check 72 % against 80 %; its RL phase was not run). Refitting
  only the scores of this recipe's actors to the label was worse still (the modes' notes in
  :mod:`vltsafe_bench.policies.modes`).
  Nor did rollouts without noise (``dagger_noise=0``, recipe ``cpu-eb18bd``, not adopted;
  records in ``results/experiments/``). Its seed-0 runs (both domains side by side, 2026-12-23,
  on a VM as slow as for ``cpu-912033``: cloning 43 min, rounds 5-6.7 min) cloned as this recipe
  does (the same seed, data and steps). Its first round's rollouts did worse: 43.5 % of the
  RandomConst-N6 rollouts succeeded, with 34 527 labelled states (``cpu-763ffd``, with noise
  0.05: 60.5 % and 22 681), 49 % in AllFragileConst-N6 (56.5 %); but that was the machine, not the
  noise: on the same kind of machine (an AMD EPYC) the cloning's losses repeat to four digits and
  the same cloned actor with noise 0.05 rolled 45.5 % and 48 % (the ``cpu-ad6cd9`` runs below),
  while ``cpu-763ffd`` had cloned another actor on the machine of its runs. The later
  rounds rolled out about as well (61.5-78.5 % and 62-78 %, the last 78 % and 77 %), but
  after the 12 rounds its actors solved 149 (AllFragileConst-N6) and 150 (RandomConst-N6) of the
  200 training-range scenes against this recipe's 152 and 154 (the last round's checkpoint, the
  actor of ``best.zip`` after pre-training, beside this recipe's ``best.zip`` in one call of
  ``scripts/check_scenes.py`` a domain; their checks after pre-training 73 % and 82 %, against
  72 % and 80 %; the RL phase was not run). Of the rounds' noise levels tried, 0.05 is the best:
  0 gave 149 and 150, 0.1 gave 140 and 140.

  A quarter demonstrations in the rounds' cloning, three quarters the relabelled rollouts
  (``dagger_demo_share=0.25``, from 0.5; recipe ``cpu-ad6cd9``, adopted 2026-12-24, the recipe of
  this preset since) made better actors: after the 12 rounds its seed-0 actors solved 158
  (AllFragileConst-N6) and 160 (RandomConst-N6) of the 200 training-range scenes from seed
  780 000 against ``cpu-763ffd``'s 152 and 154 (``scripts/check_scenes.py``, each beside the
  ``cpu-763ffd`` ``best.zip`` in one call; the most of any recipe tried). Why it can help: the
  actor fails in the states it reaches itself, and the rounds' rollouts (about 27 000 labelled
  states a round, 250 000 kept) are where those are; half of every cloning batch from the
  demonstrations kept pulling the actor toward the demonstrator's own states. Both runs side by
  side on an AMD EPYC VM: datasets 23-24 min, cloning 38 min, rounds 3.6-5.3 min. The first
  round rolled the same cloned actor as ``cpu-eb18bd`` (45.5 % and 48 %), the last 75 % and
  76.5 %.
  Action chunks on top of it did not help (``TransformerConfig(actor_horizon=8)``: each candidate
  also predicts the next 7 actions, cloned on their labels; recipe ``cpu-30367f``, not adopted;
  records in ``results/experiments/``). Its seed-0 runs (both domains side by side on the same
  kind of VM, 2026-12-24; datasets 27 min, cloning 40.5-42 min, rounds about 4.3 min) rolled out
  as well in the rounds (48.5 % and 52.5 % in the first, the last 75.5 % and 72 %), but after the
  12 rounds its actors solved 147 (AllFragileConst-N6) and 150 (RandomConst-N6) of the 200
  training-range scenes against ``cpu-ad6cd9``'s 158 and 160 in the same calls (more object
  failures: 27 and 30 against 21 and 22). The runs were stopped there.
  Nor did the mean of the last rounds' actors (``dagger_average_rounds=6``: the actor leaving the
  rounds is the parameter-wise mean of the actors after rounds 7-12; recipe ``cpu-75b57b``, not
  adopted; records in ``results/experiments/``). Where it came from: from round to round the
  rollouts' SafeSucc moves by several points (seed 1 in AllFragileConst-N6: 76.5, 76, 64.5,
  77.5 and 69.5 % in rounds 8-12), and on that run the actors after rounds 7-12 solved 140, 152,
  149, 151, 146 and 149 of the 200 training-range scenes, their mean 157. But its seed-0 runs
  (both domains side by side, 2026-12-24; their rounds repeated ``cpu-ad6cd9``'s to four digits)
  gave means that solved 152 (AllFragileConst-N6) and 154 (RandomConst-N6) against 158 and 160
  for ``cpu-ad6cd9``'s ``best.zip``, their last round's actor. The runs were stopped there.
  There the actors after rounds 1-12 solved 118, 106, 120, 120, 135, 145, 148, 138, 140, 149,
  152 and 158 (AllFragileConst-N6) and 110, 132, 144, 136, 140, 142, 143, 146, 147, 148, 156 and
  160 (RandomConst-N6) of those scenes: the last round's actor was the best and still rising, so
  the earlier rounds only pulled the mean down.
  Nor did more rounds (``dagger_rounds=16``: rounds 13-16 draw their scenes one at a time, so
  these runs went on from the seed-0 runs' round-12 checkpoints; recipe ``cpu-cf8c2f``, not
  adopted; records in ``results/experiments/``). The rise had ended: the actors after rounds
  13-16 solved 160, 150, 156 and 160 (AllFragileConst-N6) and 160, 161, 159 and 158
  (RandomConst-N6) of the same 200 scenes, against 158 and 160 after round 12, and the four
  rounds cost about 14 minutes. On the same 200 AllFragileConst-N6 scenes the demonstrator
  itself solved 161 (``python scripts/diagnose_failures.py --method planner --demonstrator
  --scenes 200 --first 780000``; records in the ``cpu-cf8c2f`` folder): the actor after the
  rounds is at its demonstrator's level, though not on the same scenes (22 fail for both, 20 for
  the actor only, 17 for the demonstrator only).
  Nor did polishing the last round's actor (the rounds clone at a constant 3e-4): 4 000 more
  cloning steps on the ``cpu-ad6cd9`` seed-0 AllFragileConst-N6 run's data (its demonstrations,
  openings and the labelled states of its replay buffer), the rate falling from 3e-4 to 1e-5,
  took the cloning loss from 0.128 to 0.118, but the actor solved 156 and 154 of the 200
  training-range scenes after 2 000 and 4 000 steps against 158 before (``python
  scripts/clone_offline.py RUN --variants box_relative --init RUN/best.zip --skip-best --steps
  4000``, 2026-12-24, beside two training runs).
  Nor did a stronger pull towards the labels in the RL phase (``bc_weight=5``, from 1; recipe
  ``cpu-6fabf1``, not adopted; records in ``results/experiments/``; both domains went on from
  the seed-0 runs' round-12 checkpoints, so their actor left the rounds as ``cpu-ad6cd9``'s). The
  RL phase still took the actor down: its periodic checks went from 73 to 69 % (AllFragileConst-N6)
  and from 81 to 77 % (RandomConst-N6) of 100 scenes (``cpu-ad6cd9``: to 65 and 77 %), and its
  final actor solved 130 and 150 of the 200 training-range scenes against 158 and 160 before
  the RL phase, with 54 and 34 object failures against 21 and 22.
  Nor did a longer pre-training of the critic (``critic_pretrain_steps=12_000``, from 3 000;
  recipe ``cpu-f1262c``, not adopted; records in ``results/experiments/``; the same fork from
  round 12). Where the critic should guide the RL phase it cannot rank the actor's own
  candidates: taking the one it values most (``scripts/check_scenes.py --choose-by-critic``)
  solved 92 (AllFragileConst-N6) and 104 (RandomConst-N6) of the 200 scenes after 12 000 steps
  and 66 and 107 after 3 000, against 158 and 160 with the actor's scores. The RL phase took the
  checks from 73 to 66 % and from 81 to 72 %, and the final actor solved 131 and 153 of
  the 200 scenes. The 9 000 extra steps cost about 39 minutes side by side.
  Nor did a demonstrator that passes the same objects 3 mm higher in the hover layer
  (``hover_height`` 0.123 and ``hover_margin`` 0.007 in ``demo_options``, from the planner's
  0.12 and 0.004, so the same objects block that layer; recipe ``cpu-62f9b9``, not adopted;
  records in ``results/experiments/``). Where it came from: 13 of the ``cpu-ad6cd9`` seed-0
  actor's 21 object failures on the 200 training-range AllFragileConst-N6 scenes above came
  with the box lifted, 9 of them over the object, the box's underside 5-12 mm above its top in
  the step before, 7 of those with the box's centre at 0.116-0.153 m (the hover layer is at
  0.12 m, where the demonstrator keeps at least 9 mm over an object's top). The demonstrator
  itself lost nothing: it solved 162 of those scenes against 161 (``python
  scripts/diagnose_failures.py --method planner --demonstrator --set hover_height=0.123 --set
  hover_margin=0.007 --scenes 200 --first 780000``). Its seed-0 AllFragileConst-N6 run (from scratch, 2026-12-24, beside
  the RandomConst-N6 run at the lowest priority; datasets 11.5 min, cloning 34 min, rounds
  3.6-4.7 min) rolled out better in its first round (56.5 % against 48 %) and as well in the
  last (77.5 % against 76.5 %), but its actors after rounds 10-12 solved 141, 147 and 146 of the
  200 scenes against 149, 152 and 158 for ``cpu-ad6cd9``'s, with more object failures (26
  against 21 after round 12). Its seed-0 RandomConst-N6 run (started with it, at the lowest
  priority: datasets 35 min, cloning 34.5 min, rounds 4.2-6.5 min) rolled out 47 % in its first
  round (``cpu-ad6cd9``: 45.5 %) and 72.5 % in the last (75 %); its actor after round 12
  solved 150 of the 200 RandomConst-N6 scenes against ``cpu-ad6cd9``'s 160 (object failures 25
  against 22). Both runs were stopped there.
  Nor did a demonstrator that solves more of those scenes (``drag_reserve`` 0.25 and
  ``stop_to_descend`` in ``demo_options``: pull-outs that leave room for the top box's drag, and
  a stop before each descent as before each climb; recipe ``cpu-ed920e``, not adopted; records
  in ``results/experiments/``). The demonstrator solved 168 of the 200 training-range
  AllFragileConst-N6 scenes from 780 000 against 161 (``python scripts/diagnose_failures.py
  --method planner --demonstrator --set drag_reserve=0.25 --set stop_to_descend=true --scenes 200
  --first 780000``; none of its object failures with the box lifted, against 3) and 182 of the
  RandomConst-N6 ones against 181. But its seed-0 AllFragileConst-N6 actors (from scratch,
  2026-12-24, beside the RandomConst-N6 run at the lowest priority; demonstrations 85 %
  successful, cloning 33 min, rounds 4.1-5.1 min) rolled out 44.5 % in the first round and
  53-73.5 % after, and after rounds 6, 9, 10, 11 and 12 they solved 123, 131, 121, 130 and 127
  of the 200 scenes against ``cpu-ad6cd9``'s 145, 140, 149, 152 and 158: fewer object failures
  after round 12 (12 against 21) but 54 timeouts against 21, and 7 stack failures. In the first
  100 of those scenes 30 of its failures were timeouts, all with the box lifted, 25 of them
  hanging at 0.18 m or higher (the cruise layer), 14 where the planner still had a way into the
  goal (``python scripts/diagnose_failures.py <its round-12.zip> --scenes 100 --first 780000``):
  the actor learnt to stop before going down, not to go down after. Both runs were stopped there
  (the RandomConst-N6 run in its cloning).
  Nor did ``drag_reserve`` 0.25 alone (recipe ``cpu-1e5dbf``, not adopted; records in
  ``results/experiments/``; its demonstrator solved 164 of those AllFragileConst-N6 scenes, 3 stack
  failures fewer and no scene lost). Its seed-0 AllFragileConst-N6 run (from scratch, 2026-12-24/25,
  beside other runs and diagnostics: demonstrations 83 % successful, cloning 39 min, rounds 4.4-6.4
  min) rolled out 44.5 % in the first round and 76.5 % in the last (``cpu-ad6cd9``: 48 and 76.5 %);
  its actors after rounds 11 and 12 solved 143 and 151 of the 200 scenes against 152 and 158. How
  far apart seeds of one recipe fall on those scenes: ``cpu-ad6cd9``'s seed-1 and seed-2 actors
  after the rounds (their ``best.zip``) solved 149 and 147, so the 158 its recipes are held against
  is the best of three seeds (mean 151.3), and a recipe a few scenes below it on one seed is within
  that spread.
  Nor did a demonstrator that solves more scenes still (``drag_reserve`` 0.25, ``pull_angle_margin``
  5 on a ``fan_step_deg`` 5 fan: pull-outs that stay safe turned 5 degrees either way, and
  ``descent_capture`` 0.005; recipe ``cpu-a38624``, not adopted; records in
  ``results/experiments/``). Its demonstrator solved 166 of the 200 training-range
  AllFragileConst-N6 scenes (the same 166 without ``descent_capture``, records of ``cpu-d28b59``)
  and 184 of the RandomConst-N6 ones, against 161 and 181. Its seed-0 runs (both domains side by
  side from scratch, 2026-12-25: demonstrations 84 % and 88 % successful, cloning 28 min, rounds
  3.2-4.3 min) rolled out 45 % and 56 % in the first round and 75 % and 79.5 % in the last
  (``cpu-ad6cd9``: 48 and 45.5 %, then 76.5 and 75 %), but after round 12 its actors solved 136
  (AllFragileConst-N6) and 154 (RandomConst-N6) of the 200 scenes against ``cpu-ad6cd9``'s 158
  and 160 in the same calls, below that recipe's seed spread in AllFragileConst-N6. More of its
  failures come on the table just after the pull-out (8 object failures against 2) and hanging
  with the box lifted (30 timeouts against 20; ``scripts/diagnose_failures.py``, whose rollouts
  gave it 135, records in its folder). With ``cpu-ed920e`` and ``cpu-1e5dbf`` that makes three
  demonstrators that solve more scenes and clone into worse actors: what the learner needs is a
  demonstrator it can follow, not one that succeeds more often. The runs were stopped there.

  Nor did cloning the rounds on still fewer demonstrations (``dagger_demo_share=0.1``, from 0.25,
  the direction of the one change that helped; recipe ``cpu-596a76``, not adopted; records in
  ``results/experiments/``). Its seed-0 runs (both domains side by side, 2026-12-25, started from
  scratch and resumed from a checkpoint in their cloning: demonstrations 83 % and 88 % successful,
  rounds 3-4 min) rolled out 41 % and 53 % in the first round and 75 % and 71 % in the last, and
  after round 12 their actors solved 141 (AllFragileConst-N6) and 145 (RandomConst-N6) of the 200
  training-range scenes against ``cpu-ad6cd9``'s 158 and 160 (``scripts/check_scenes.py``; 37
  timeouts against 21 in AllFragileConst-N6, 32 object failures against 22 in RandomConst-N6), in
  AllFragileConst-N6 below that recipe's seed spread (147-158). The runs were stopped there.

  Nor did a demonstrator with more of the planner's lag feedback (``lag_feedback`` 0.75 in
  ``demo_options``, from 0.5; recipe ``cpu-8c2cce``, not adopted; records in
  ``results/experiments/``). On the 200 training-range AllFragileConst-N6 scenes from 780 000 it
  solved 163 (0.5: 161; 1.0: 165; the ``planner`` method itself 164; ``python
  scripts/diagnose_failures.py --method planner --demonstrator --set lag_feedback=0.75 --scenes
  200 --first 780000``), and of the failures of each 26-27 end with no way into the goal left at
  the planner's margins: the box centre reaches only x >= -0.42 m (the mocap's x floor plus the
  suction offset), 12 of the goal region's 40 cm in x, and objects there block it. Its seed-0
  AllFragileConst-N6 run (alone from scratch, 2026-12-25: demonstrations 83 % successful in 155 s,
  openings 184 s, cloning 28 min at a higher loss, 0.105 against ``cpu-ad6cd9``'s 0.092 after the
  20 k steps, rounds about 3 min) rolled out 41.5 % in the first round and 74 % in the last, and
  its actors after rounds 11 and 12 solved 142 and 145 of the 200 scenes against ``cpu-ad6cd9``'s
  152 and 158 (28 object failures against 21), below that recipe's seed spread. The run was
  stopped there.

  Nor did more rollouts a round (``dagger_episodes=300``, from 200; recipe ``cpu-5627ae``, not
  adopted; records in ``results/experiments/``) or more candidate actions
  (``TransformerConfig(actor_modes=6)``, from 4; recipe ``cpu-1f9bde``, not adopted; records there
  too). Their seed-0 AllFragileConst-N6 runs (side by side from the cached datasets, 2026-12-25:
  cloning 26.5 and 27 min, to a loss of 0.086 and 0.112; rounds 3.6-4.2 and 3-3.4 min) rolled out
  59.3 % and 44.5 % in the first round and 78.7 % and 73.5 % in the last, and their actors after
  rounds 12 and 11 solved 156 and 134 (300 rollouts) and 152 and 141 (6 candidates) of the 200
  training-range scenes against ``cpu-ad6cd9``'s 158 (``scripts/check_scenes.py``, in the same
  calls), within that recipe's seed spread. Nor does combining actors: taking in every state
  whichever of three actors' actions lies nearest the other two solved 156 with the 300-rollout
  run's actors after rounds 10-12 and 158 with the three round-12 actors of ``cpu-ad6cd9``,
  ``cpu-5627ae`` and ``cpu-1f9bde``, no more than the best member (a scratch check, counts in the
  ``cpu-5627ae`` records). The runs were stopped there.

  Nor did labelling a successful rollout with its own actions (``dagger_success_labels``:
  self-imitation where the actor succeeds, the expert's labels where it fails; recipe
  ``cpu-4fde99``, not adopted; records in ``results/experiments/``). Where it came from: the
  ``cpu-ad6cd9`` seed-0 AllFragileConst-N6 actor solves 17 of the 200 training-range scenes that
  its demonstrator fails, and there the expert's labels pull it back to the demonstrator's way.
  Its seed-0 runs (both domains side by side from the cached datasets, 2026-12-25: cloning 28.6
  and 28.8 min, the same cloned AllFragileConst-N6 actor as ``cpu-5627ae``'s; rounds 3.5-4.7 min)
  fitted the rounds' labels more closely (cloning loss 0.103-0.116 in both domains against
  0.125-0.141 for ``cpu-5627ae`` in rounds 1-8) but rolled out worse: 64-68 % in
  AllFragileConst-N6 rounds 6-8 (``cpu-5627ae`` from the same actor: 71-77.7 %), 50.5-61 % in
  RandomConst-N6 rounds 1-7. Its AllFragileConst-N6 actor after round 8 solved 130 of the 200
  scenes against 152 for ``cpu-5627ae``'s round-8 actor in the same call (``cpu-ad6cd9``'s: 138),
  with 51 timeouts against 32: copying the successful rollouts keeps their hesitations too. The
  runs were stopped there.

  Nor did weighing the cloning rows near a constraint more (``near_constraint_weight=4``: rows
  whose next state's safety margin is below 15 mm count four times as much, the batch's weights
  rescaled to a mean of 1; recipe ``cpu-04ab24``, not adopted; records in
  ``results/experiments/``). Where it came from: 13 of the ``cpu-ad6cd9`` seed-0
  AllFragileConst-N6 actor's 21 object failures on the 200 training-range scenes come with the box
  lifted, a few millimetres over the object, and about a tenth of the demonstrated states lie that
  near a constraint. Its seed-0 runs (both domains side by side from the cached datasets,
  2026-12-25: cloning 26.4 min, rounds 3.1-3.7 min) rolled out 52 % and 46.5 % in the first round
  and 76 % and 73 % in the last, and after round 12 their actors solved 149 (AllFragileConst-N6)
  and 152 (RandomConst-N6) of the 200 scenes against ``cpu-ad6cd9``'s 158 and 160 in the same
  calls. In AllFragileConst-N6 the weights did what they were for, 8 object failures with the box
  lifted against 13 (16 in all against 21), but it timed out in 35 scenes against 21, 14 of them
  with the planner still having a way into the goal against 7 (``scripts/diagnose_failures.py``,
  records in its folder). Of seven such timeouts traced step by step (a scratch check, not in the
  repo; output in its folder), three of this actor's and four of ``cpu-ad6cd9``'s, six end with
  the box at cruise height at or beside the goal region, three of them against the edge of the
  mocap's y range (0.3 or 0.8 m) and two against the box's x floor (-0.42 m), where the
  relabelling expert's labels turn from step to step between pushing on along the limit and going
  down; in the seventh the box hovers at 0.12 m over the middle of the table while the labels say
  climb. The runs were stopped there.

  Nor did a demonstrator and labeller that settle on their own cell (``settle_on_own_cell`` in
  ``demo_options``, so in the relabelling expert too; recipe ``cpu-5831f9``, not adopted; records
  in ``results/experiments/``). Where it came from: the timeouts of ``cpu-04ab24`` above, where
  the labels flip at the workspace's edge; with it the demonstrator solved 167 of the 200
  training-range AllFragileConst-N6 scenes against 161 and lost none (``python
  scripts/diagnose_failures.py --method planner --demonstrator --set settle_on_own_cell=true
  --scenes 200 --first 780000``). Its seed-0 AllFragileConst-N6 run (2026-12-25, mostly alone,
  interrupted after round 10 and resumed from its checkpoint: demonstrations 84 % successful in
  280 s, openings 264 s, cloning 30.3 min to a loss of 0.066 against ``cpu-ad6cd9``'s 0.091,
  rounds 2.9-5.1 min) rolled out 51 % in the first round and 71-81 % in rounds 10-12
  (``cpu-ad6cd9``: 48 and 72-76.5 %), but its actors after rounds 10-12 solved 144, 152 and 148 of
  the 200 scenes against ``cpu-ad6cd9``'s 149, 152 and 158 (27 object failures and 25 timeouts
  after round 12, against 21 and 21): the labels' flips at the edge were not what kept the actor
  from the goal. The run was stopped there, and its RandomConst-N6 run in its demonstrations.

  Nor did twice the demonstrations (``demo_episodes=3_000``, from 1 500; recipe ``cpu-5903cb``,
  not adopted; records in ``results/experiments/``). Its seed-0 AllFragileConst-N6 run (alone from
  scratch, 2026-12-25: demonstrations 84 % successful in 406 s, openings 250 s, cloning 33.2 min
  to a loss of 0.107 against ``cpu-ad6cd9``'s 0.091, rounds 3.4-3.8 min) rolled out 54.5 % in the
  first round and 71-77 % in rounds 6-12 (``cpu-ad6cd9``: 48 and 66.5-79 %), but its actors after
  rounds 7, 10, 11 and 12 solved 150, 142, 146 and 147 of the 200 training-range scenes against
  ``cpu-ad6cd9``'s 148, 149, 152 and 158 (after round 12: 21 object failures and 31 timeouts,
  against 21 and 21), within that recipe's seed spread. The run was stopped there.

  How far one set of 200 scenes can be trusted: on a second set (seeds 950 000 + i, ``python
  scripts/check_scenes.py --env VLTSafe/AllFragileConst-N6-v0 --first 950000 --scenes 200 ...``,
  2026-12-25; records in the ``cpu-5903cb`` folder) ``cpu-ad6cd9``'s seed-0, seed-1 and seed-2
  actors solved 149, 142 and 151 (from seed 780 000: 158, 149 and 147), and the round-12 actors of
  ``cpu-5903cb``, ``cpu-5627ae``, ``cpu-1f9bde`` and ``cpu-5831f9`` solved 152, 148, 148 and 143
  (from 780 000: 147, 156, 152 and 148). The 158 the recipes above were held against was the best
  of many actors on one set, so it is optimistic: a recipe a few scenes below it there is not
  worse. None of these actors solved 160 of 200 on the second set.

  Nor did larger networks (``TransformerConfig(head_hidden=(256, 256))``, from (64, 64), in the
  actor's candidate head and the critic's head: recipe ``cpu-5016d1``; with ``n_layer=3`` too, one
  more transformer block in each: recipe ``cpu-33786c``; neither adopted; records in
  ``results/experiments/``). Where it came from: no recipe above had changed the networks' sizes,
  and the cloning loss of ``cpu-ad6cd9`` stays near 0.09-0.1 from 2 500 to 20 000 steps. Their
  seed-0 AllFragileConst-N6 runs (side by side, 2026-12-25: the first from scratch, demonstrations
  83 % successful in 340 s, openings 231 s, cloning 29 min; the second from those datasets,
  cloning 41 min, rounds 4-5.3 min) fitted the labels a little more closely (cloning loss 0.088 and
  0.086 after the 20 k steps, 0.130 and 0.131 in round 12, against 0.091 and 0.136) and rolled out
  72-79.5 % and 68.5-79 % in rounds 6-12 (``cpu-ad6cd9``: 66.5-79 %), but their actors after round
  12 solved 150 and 149 (``cpu-5016d1``) and 150 and 153 (``cpu-33786c``) of the two sets of 200
  training-range scenes (seeds 780 000 + i and 950 000 + i) against ``cpu-ad6cd9``'s 158 and 149,
  within that recipe's seed spread; the three-block run reached round 12 after 104 minutes. The
  capacity of the networks is not what keeps the actor below its demonstrator. Both runs were
  stopped there.

  How much a labeller with narrower margins could add where the demonstrator has no way into the
  goal: with its hard margin cut from 5 to 2 mm and its goal inset from 4 to 1 mm, the
  demonstrator solved 163 of the 200 training-range AllFragileConst-N6 scenes from 780 000 against
  161 (three timeouts and one object failure turned into successes, two new object failures), and
  25 of its failures still ended with the goal out of reach at the planner's margins; with no
  margin beyond the contact threshold, no inset and a 1 cm comfort margin it solved 156 (16 object
  failures against 5; ``python scripts/diagnose_failures.py --method planner --demonstrator --set
  hard_margin=0.002 --set goal_inset=0.001 --scenes 200 --first 780000``, 2026-12-25; records in
  ``results/experiments/demonstrator-margins-AllFragileConst-N6/``). In about one scene in eight
  the part of the goal region that the box can reach (x >= -0.42 m) is taken by objects it may not
  touch, and narrower margins open few of those: a fallback to narrower margins where the labeller
  has none would label about three more scenes in 200, not the ten the actor lacks. No run was
  trained on it.

  Measured run times are in the README's Status section.
- ``smoke``: a few hundred steps, for tests and for checking an installation.

Run: ``vltsafe-bench train --method vltsafe --preset cpu --out runs/vltsafe-cpu-s0 --seed 0``
(or ``python baselines/vltsafe.py --preset cpu --out ...``; same arguments).
"""
from vltsafe_bench.policies.transformer import TransformerConfig
from vltsafe_bench.training.config import CPU_SCHEDULE, DEMO_SEEDED, SMOKE, TrainConfig, policy_of

METHOD = "vltsafe"
POLICY = policy_of(METHOD)  # the SB3 policy class, from the method table

PRESETS: dict[str, TrainConfig] = {
    "paper": TrainConfig(policy=POLICY),
    "cpu": TrainConfig(
        policy=POLICY,
        transformer=TransformerConfig(actor_modes=4, box_relative=True),
        **(DEMO_SEEDED | {"dagger_demo_share": 0.25}),
        **CPU_SCHEDULE,
        total_steps=15_000,
        batch_size=64,
        buffer_size=250_000,
        eval_every=15_000,
        checkpoint_every=15_000,
    ),
    "smoke": TrainConfig(
        policy=POLICY,
        **SMOKE,
    ),
}
