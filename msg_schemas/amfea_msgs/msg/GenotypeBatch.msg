# A lease of individuals for one evaluator (evolver -> evaluators, /amfea/genotypes).
# All individuals of a batch belong to one task; parameters are the decoded networks, concatenated.
string run_id
uint32 generation
uint64 lease_id
string evaluator_id            # the addressee; other evaluators ignore the batch

uint32 task_index
string task                    # Metaworld name, e.g. reach-v3
uint32[] architecture          # layer widths (n_in, h1, ..., n_out)
string activation              # relu_linear (ReLU hidden, linear output clipped to [-1, 1]) | tanh | relu (tanh output)
uint64[] individual_ids
float32[] parameters           # len(individual_ids) x param_count(architecture), row-major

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
                               # episodes = episodes per policy; seed = the env's seed; one policy (task_index its
                               # task), its one individual id the job's key (a validation candidate, a deployed policy)

# HMAC-SHA256 with the run key over the canonical encoding of every other field (amfea_ros.orchestration.auth.canonical)
uint8[] mac
