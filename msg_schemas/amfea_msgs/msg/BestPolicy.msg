# The best policy of one task (/amfea/best_policy, transient local: a late subscriber gets every task's current best).
string run_id
uint32 task_index
string task
uint32[] architecture          # layer widths (n_in, h1, ..., n_out)
string activation              # relu_linear (ReLU hidden, linear output clipped to [-1, 1]) | tanh | relu (tanh output) | phase (the gated waypoint controller of amfea_ros/policy/phase.py: its parameters are no network's)
float32[] parameters           # W1 (out x in, row-major), b1, W2, b2, ...
float64 fitness
float32 success
uint32 generation
uint64 individual_id

# HMAC-SHA256 with the run key over the canonical encoding of every other field (amfea_ros.orchestration.auth.canonical)
uint8[] mac
