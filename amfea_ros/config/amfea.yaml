# Default parameters of the amfea_ros nodes, generated from amfea_ros/settings.py
# (python -m amfea_ros.settings yaml > amfea_ros/config/amfea.yaml); docs/ros_api.md explains them.
evolver:
  ros__parameters:
    tasks: "MT10"  # MT10, MT50, or a comma list of Metaworld task names (duplicates allowed)
    seed: 0  # seed of the run: the engine's generator, fixed goals and goal draws derive from it
    output_dir: ""  # output directory: config, run log, checkpoints, best policies, summary; empty: a new folder runs/<time>_<tasks>_s<seed> (runs/latest points to the newest); a folder that holds a run is refused unless resume or overwrite is set
    checkpoint_every: 10  # checkpoint every N generations (and always at the end and on a stop)
    resume: false  # continue the run in output_dir with the settings recorded in its config.json (given settings must agree, but generations); a folder without a run starts one
    overwrite: false  # replace the run that output_dir holds (its files are deleted first)
    preset: "demo"  # the preset the run was started from (--preset; in config.json, for the reader: a run is defined by its settings, which the preset only filled in)
    shared_layers: -1  # phi_sh, leading layer positions shared by all tasks; -1: every position
    activation: "relu_linear"  # the policy: relu_linear (ReLU hidden, linear output clipped to the action box, as in the authors' code) | tanh (hidden and output) | relu (hidden; tanh output) | phase (a gated waypoint controller: amfea_ros/policy/phase.py; needs hidden_layers none, obs_norm none, input_frame world)
    hidden_layers: ""  # hidden widths of every task's policy network, comma separated (e.g. 64,64); empty: Table I's by the task's complexity (256,128,128 and one or two more 128s); none: no hidden layer, a linear policy clipped to the action box
    obs_norm: "none"  # input normalisation: none | rollout (each input centred and scaled by the range it takes in rollouts of a random walk of actions on 10 goals per task, measured at the run's start and folded into the first layer of every decoded network: amfea_ros/envs/normaliser.py)
    input_frame: "world"  # coordinates the genes encode the first layer in: world (Metaworld's observation as it is) | relative (objects and goal as offsets from the hand, the previous frame as the change since it; a fixed change of coordinates folded into the first layer of every decoded network, so policies still read raw observations: amfea_ros/envs/normaliser.py)
    pop_per_task: 10  # P_k, individuals per task (Table II: 60)
    generations: 60  # maxGen, generations after the initial population (Table II: 1000; 600 in RQ1)
    variant: "adaptive"  # adaptive (A-MFEA-RL) | no_transfer | full_transfer | mfea (classic MFEA, scalar rmp) | improved (adaptive + success-first selection, clone removal, mutation of every child)
    rmp_init: 0.8  # start_rmp, every off-diagonal entry of the RMP tensor at generation 0 (Table II)
    rmp_min: 0.15  # lower clip of eq. (5) (Table II)
    rmp_max: 0.95  # upper clip of eq. (5) (Table II)
    alpha: 0.01  # decrease of an RMP entry per worse offspring, eq. (5) (Table II)
    beta: 0.1  # increase of an RMP entry per better offspring, eq. (5) (Table II)
    rmp_update: "reference"  # how eq. (5) is applied: reference (the authors' code: the directional entry rmp[helped, helping] per child, clipped after each, a tie counts as worse) | symmetric (counts of a generation summed over both directions of a pair, one clip per generation, ties ignored)
    mfea_rmp: 0.3  # the fixed random mating probability of the mfea variant
    sbx_eta: 2.0  # SBX distribution index (the authors' code; Table II gives none)
    sbx_variant: "authors"  # authors (every gene of a crossed layer blended, one spread per gene for both children, as in the authors' code) | independent (a spread per child) | textbook (per-gene 0.5, swap)
    mutation_eta: 5.0  # polynomial mutation distribution index (the authors' code; Table II gives none)
    mutation_prob: 0.0  # per-gene mutation probability; 0: 1/D with D the genotype size
    init_weight_scale: 0.0  # 0: initial genes uniform over the whole box, as in the authors' code; otherwise initial parameters uniform in +-this (genes near the box centre)
    improved_mutation_genes: 4.0  # improved variant only: expected genes mutated per child (per-gene probability this / D), crossed children too
    clearing_radius: 0.0  # 0: the paper's selection; otherwise clearing (Petrowski 1996), beyond the paper: a candidate within this root-mean-square gene distance (over its task's genes) of a better one its task keeps survives only where a place would stay empty
    search: "ga"  # ga: the paper's genetic search (SBX between parents, polynomial mutation) | ars: an evolution strategy per task beyond the paper (antithetic samples around a mean per task, transfer as the RMP-gated layer-wise exchange with other tasks' elites; pop_per_task is then the archive each task deploys from: docs/algorithm.md) | cma: the same frame with a separable CMA-ES of pycma per task (2 es_directions samples, step es_noise)
    es_directions: 8  # ars: antithetic pairs per task and generation (equal shares); cma: half the samples per task and generation
    es_top: 0  # ars: the best directions of a task its mean moves along (ARS's b); 0: all
    es_step: 0.02  # ars: step size of the mean, in parameter units
    es_noise: 0.03  # ars: standard deviation of the samples around the mean, in parameter units (cma: the initial step size)
    es_shaping: "ars"  # ars: the top directions' return differences over their standard deviation (Mania et al. 2018) | centred_rank: centred ranks of all samples (Salimans et al. 2017)
    es_migrants: 2  # ars: transfer candidates per task and generation (an RMP-gated layer-wise copy of another task's elite into the task's mean)
    es_solved_success: 0.0  # ars: 0, equal shares; otherwise a task whose deployed policy succeeded on this share of the fresh goals of the last es_solved_window generations keeps es_solved_directions pairs, the rest going to the unsolved tasks
    es_solved_directions: 2  # ars: pairs a solved task keeps
    es_solved_window: 5  # ars: generations a task's success is judged over
    goals: "fixed"  # fixed: one goal per task for the run (MT-10); random: new goals every generation, the same E for every individual of it (MT-10-R); per_episode: a fresh goal for every episode of every individual (MT-10-R as the authors' code draws it)
    episodes: 1  # E, episodes per evaluation (Table II: 300); fitness is their median return
    steps: 150  # S, steps per episode (200 in the authors' code; Table II gives none)
    reevaluate_survivors: true  # randomized goals: the survivors are evaluated again with every generation's offspring, on the same goals, so that selection compares like with like (each generation costs 2 P evaluations); false: survivors keep the fitness they earned (the authors' code; P evaluations)
    early_success_bonus: 0.0  # 0: the paper's plain return over S steps; > 0: an episode ends at its first success and earns this per step not run (10 is Metaworld's largest per-step reward)
    early_success_bonus_form: "per_step"  # per_step: early_success_bonus for every step not run; authors: the authors' code, early_success_bonus x the env's target_reward x (S - t) for success at step t (0-based), no bonus where the env has no target_reward (0.75 is theirs)
    fitness: "return"  # return: an episode is worth its summed reward (the paper); progress: a score paying for progress and success, each term the episode's best, the episode ending at its first success (amfea_ros.fitness; docs/algorithm.md)
    held_out_episodes: 50  # episodes per task of the held-out evaluation at the end of a run, by Metaworld's own protocol (metaworld.evaluation: its goals, 500-step episodes ending at success); 0: none
    held_out_every: 20  # every N generations a cheaper held-out evaluation (held_out_subset_episodes per task) goes into the run log; 0: only at the end
    held_out_subset_episodes: 5  # episodes per task of the every-N-generations held-out evaluation
    held_out_seed: 1  # seed of Metaworld's held-out goal sets (gym.make_vec(..., seed=...))
    validation_candidates: 0  # after the last generation, the N best members of every task by fitness are judged by Metaworld's protocol on goal sets of validation_seed, and the one with the highest success is deployed (best policies, final held-out evaluation, policy server; its env steps count); 0: the best by fitness, Algorithm 1 line 32
    validation_episodes: 20  # episodes per candidate of the validation
    validation_seed: 10001  # seed of the validation's goal sets (a Metaworld seed, as held_out_seed, at least 10,000 from it)
    learner: "none"  # none: the search alone | td3: a TD3 agent per task (twin critics, an actor of the task's network in its input frame) trained on the transitions of every training evaluation; its actor is evaluated with each generation and, where it beats the task's centre on the same goals, becomes the centre (needs search ars)
    learner_sync: "none"  # none: each task's actor learns on from itself | centre: an actor whose offer lost to its task's centre starts again from the centre's genes
    learner_updates: 250  # gradient steps of every task's agent after each generation
    learner_batch: 256  # transitions per task in a gradient step
    learner_buffer_generations: 8  # the replay buffer holds the training transitions of this many latest generations (older ones are dropped, in the run folder too)
    learner_hidden: 128  # width of the critics' two hidden layers
    learner_lr: 0.0003  # Adam step size of actor and critics
    learner_gamma: 0.99  # discount
    learner_tau: 0.005  # Polyak rate of the target networks
    learner_policy_noise: 0.2  # TD3 target-policy smoothing noise (action units)
    learner_noise_clip: 0.5  # TD3 clip of that noise
    learner_policy_delay: 2  # critic steps per actor step
    learner_reward: "env"  # what the critics learn to predict: env, the env's reward | fitness, each step's share of the search's fitness (with the progress fitness, the score's increase at the step; the shares of an episode sum to its fitness)
    learner_reward_scale: 0.1  # the factor of that reward in the critics' targets
    learner_threads: 2  # torch CPU threads while the agents train (the evaluation workers wait then); fixed, so that a run stays deterministic on one machine
    lease_size: 128  # most individuals per lease (one message): a host's share of a generation goes out in one lease, in several where it holds more
    individuals_per_worker: 16  # individuals a host may hold at once per worker it announces; its lease is its share of a generation up to that
    lease_timeout_s: 120.0  # a lease goes back to the queue when its evaluator has not worked on any of its leases for this long (the timeout follows the work)
    evaluator_timeout_s: 5.0  # seconds unheard before an evaluator is gone
    linger_s: 2.0  # the evolver stays up this long after the run, and the arm after its last episode (max_episodes), serving latched topics to late subscribers
    peer_check_s: 3.0  # a starting evolver listens this long for another evolver's claim on its namespace (other hosts; on one host a lock decides at once), longer while an evolver is listed whose claim has not arrived (0: no wait)
    claim_lease_s: 5.0  # an evolver's namespace claim is alive while heard within this long (DDS liveliness lease, and republished every second); a killed evolver's claim blocks a new run no longer than this
    rmp_image_period_s: 10.0  # the evolver draws the RMP as an image on amfea/rmp_image at most this often while something subscribes to it (and at the end; needs matplotlib); 0: only at the end
    idle_wait_s: 0.25  # every node: how long an idle node waits for events before its own upkeep (a message or a timer wakes it at once; each wait costs rclpy CPU that evaluators on the same cores would have: benchmarks/idle_cpu.py); a stop request is seen within it
    no_evaluator_warning_s: 10.0  # the evolver warns (log and /diagnostics) when work waits and no evaluator has been seen for this long
    key_file: ""  # the run's key file (the membership of the run: docs/ros_api.md, Authentication); empty: $AMFEA_KEY_FILE, else (the evolver) <output_dir>/run.key, made when a run starts
evaluator:
  ros__parameters:
    fast_env: true  # step Metaworld through amfea_ros.envs.fast (bit-identical results, faster); false: the stock classes
    workers: -1  # worker processes the runner or an evaluator node evaluates on (not DDS participants: a host is one evaluator); -1: one per core; 0: in the process itself
    simulated_episode_s: 0.0  # benchmarks only: > 0 makes an evaluator node's workers a schedule whose episodes are waits of this many seconds with a made-up fitness (a fleet's scheduling and traffic without Metaworld: benchmarks/fleet.py)
    simulation_log: ""  # benchmarks only: with simulated_episode_s, the JSON file of its workers' busy intervals, its leases and its heartbeats' gaps, written as it ends
    evaluator_id: ""  # evaluator node: its id in leases and heartbeats; empty: <hostname>-<pid>
    heartbeat_period_s: 0.5  # evaluator node: seconds between heartbeats
    max_queue: 64  # evaluator node: most leases it queues per worker; more are rejected
    max_parameters: 67108864  # evaluator node: most float32 values one lease may carry; larger leases are rejected unread
    claim_lease_s: 5.0  # an evolver's namespace claim is alive while heard within this long (DDS liveliness lease, and republished every second); a killed evolver's claim blocks a new run no longer than this
    key_file: ""  # the run's key file (the membership of the run: docs/ros_api.md, Authentication); empty: $AMFEA_KEY_FILE, else (the evolver) <output_dir>/run.key, made when a run starts
    idle_wait_s: 0.25  # every node: how long an idle node waits for events before its own upkeep (a message or a timer wakes it at once; each wait costs rclpy CPU that evaluators on the same cores would have: benchmarks/idle_cpu.py); a stop request is seen within it
policy_server:
  ros__parameters:
    topic_prefix: "amfea/policy"  # prefix of the per-task observation/action topics (relative: it follows the node's namespace)
    policies: ""  # serve a finished run: its folder, its best/ folder or one best-policy .npz (every file checked at start; published on the best-policy topics as during a run); empty: serve the live run's best policies
    peer_check_s: 3.0  # a starting evolver listens this long for another evolver's claim on its namespace (other hosts; on one host a lock decides at once), longer while an evolver is listed whose claim has not arrived (0: no wait)
    claim_lease_s: 5.0  # an evolver's namespace claim is alive while heard within this long (DDS liveliness lease, and republished every second); a killed evolver's claim blocks a new run no longer than this
    key_file: ""  # the run's key file (the membership of the run: docs/ros_api.md, Authentication); empty: $AMFEA_KEY_FILE, else (the evolver) <output_dir>/run.key, made when a run starts
    idle_wait_s: 0.25  # every node: how long an idle node waits for events before its own upkeep (a message or a timer wakes it at once; each wait costs rclpy CPU that evaluators on the same cores would have: benchmarks/idle_cpu.py); a stop request is seen within it
recorder:
  ros__parameters:
    output_dir: ""  # output directory: config, run log, checkpoints, best policies, summary; empty: a new folder runs/<time>_<tasks>_s<seed> (runs/latest points to the newest); a folder that holds a run is refused unless resume or overwrite is set
    idle_wait_s: 0.25  # every node: how long an idle node waits for events before its own upkeep (a message or a timer wakes it at once; each wait costs rclpy CPU that evaluators on the same cores would have: benchmarks/idle_cpu.py); a stop request is seen within it
arm_sim:
  ros__parameters:
    task: "reach-v3"  # the Metaworld task of the scene
    seed: 0  # seed of the run: the engine's generator, fixed goals and goal draws derive from it
    steps: 150  # S, steps per episode (200 in the authors' code; Table II gives none)
    max_episodes: 0  # episodes to run before the node exits (linger_s later, refusing goals meanwhile); 0: forever
    linger_s: 2.0  # the evolver stays up this long after the run, and the arm after its last episode (max_episodes), serving latched topics to late subscribers
    observation_topic: ""  # empty: amfea/policy/<task>/observation
    action_topic: ""  # empty: amfea/policy/<task>/action
    resend_period_s: 0.5  # repeat the observation this often until a controller answers (ten times less often while one answers and its readers are unchanged: only late)
    end_on_success: true  # an episode ends at its first success (as in Metaworld's evaluation); false: it always runs `steps` steps
    camera_rate_hz: 3.0  # frames a second on amfea/arm/camera/image_raw and camera_info (rendered offscreen on a thread of its own: a frame due while one renders is skipped, the control loop never waits); 0: no camera
    camera_name: "corner"  # the scene's camera (Metaworld's: corner, corner2, corner3, topview, behindGripper, gripperPOV)
    camera_width: 320  # camera image width, pixels
    camera_height: 240  # camera image height, pixels
    idle_wait_s: 0.25  # every node: how long an idle node waits for events before its own upkeep (a message or a timer wakes it at once; each wait costs rclpy CPU that evaluators on the same cores would have: benchmarks/idle_cpu.py); a stop request is seen within it
