# Heartbeat of an evaluator (/amfea/evaluator_status), at least once per second.
string evaluator_id
string hostname
uint32 pid
string instance                # a random token drawn at the process's start: names its work topic
string state                   # idle | busy
uint64 lease_id                # lease in progress (0: none)
uint64 evaluations             # individuals evaluated since start
uint64 env_steps               # env steps since start
uint32 cached_envs             # envs built, over all its workers
uint32 workers                 # worker processes it evaluates on (leases it is given scale with them)
uint32 busy_workers            # of which evaluating now
uint64 counter                 # grows by one with every heartbeat of this process (replays are refused)

# HMAC-SHA256 with the run key over the canonical encoding of every other field (amfea_ros.orchestration.auth.canonical)
uint8[] mac
