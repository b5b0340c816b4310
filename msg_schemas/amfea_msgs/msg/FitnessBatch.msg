# Results of a lease, all of them or those ready so far (evaluators -> evolver, /amfea/fitness): each individual
# of a lease is answered once, in one reply or another.
string run_id
uint32 generation
uint64 lease_id
string evaluator_id

uint64[] individual_ids
float64[] fitness              # median episode return (or the documented fault fitness)
float32[] success              # fraction of episodes with success at any step
uint32[] steps                 # env steps used per individual
uint32 episodes
float64[] episode_returns      # len(individual_ids) x episodes, row-major
string[] errors                # per individual, empty when the evaluation was clean
float64 seconds                # wall time of the lease so far (from its start to this reply)

# HMAC-SHA256 with the run key over the canonical encoding of every other field (amfea_ros.orchestration.auth.canonical)
uint8[] mac
