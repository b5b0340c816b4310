# A lease: what one evaluator is to evaluate (evolver -> that evaluator, on its own work topic
# amfea/evaluators/<id>/<instance>/leases). Training work: every individual of the generation the evolver hands that
# evaluator at once, of any tasks (as many as its workers can take, up to lease_size), signed once; or one policy to
# judge on held-out goals.
string run_id
uint32 generation
uint64 lease_id
string evaluator_id            # the addressee; other evaluators refuse the batch

# The individuals, grouped by task. Group g is the group_sizes[g] consecutive ids of individual_ids after those of
# the groups before it, of task task_indices[g] (Metaworld name tasks[g], e.g. reach-v3), whose network has the
# layer widths architectures[a_g : a_g + layers[g]] (n_in, h1, ..., n_out), a_g the sum of layers[:g].
uint32[] task_indices
string[] tasks
uint32[] group_sizes
uint32[] layers
uint32[] architectures
string activation              # relu_linear (ReLU hidden, linear output clipped to [-1, 1]) | tanh | relu (tanh output) | phase (the gated waypoint controller of amfea_ros/policy/phase.py: its parameters are no network's)
uint64[] individual_ids
float32[] parameters           # every individual's decoded network (W1, b1, W2, ...), in the order of individual_ids,
                               # concatenated: one flat array

# How to evaluate (the same for every batch of a run)
uint32 episodes
uint32 steps
string goals                   # fixed | random | per_episode
int64 seed                     # run seed (fixed goals derive from it)
uint64[] episode_seeds         # goal seeds of the E episodes (random goals; per_episode: with each individual id)
float64 early_success_bonus    # 0: off; > 0: end on success, add this per step not run
string early_success_bonus_form  # per_step | authors (bonus x the env's target_reward x steps left)
string fitness                 # return (summed reward) | progress (amfea_ros.fitness.ProgressScore)

# A held-out evaluation instead (Metaworld's own protocol: its goal sets, 500-step episodes ending at success):
string held_out_protocol       # "" for training; MT10 | MT50 (the suite's env) | custom (custom-mt-envs)
                               # episodes = episodes per policy; seed = the env's seed; one policy (one group of
                               # one), its one individual id the job's key (a validation candidate, a deployed policy)

# HMAC-SHA256 with the run key over the canonical encoding of every other field (amfea_ros.orchestration.auth.canonical)
uint8[] mac
