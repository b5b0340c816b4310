# Default parameters of the amfea_ros nodes (docs/ros_api.md explains each one).
evolver:
  ros__parameters:
    tasks: "MT10"              # MT10, MT50, or a comma list of Metaworld names (duplicates allowed)
    goals: "fixed"             # fixed (MT-10) | random (MT-10-R)
    pop_per_task: 60           # P_k
    generations: 100           # maxGen
    episodes: 1                # E
    steps: 150                 # S
    seed: 0
    variant: "adaptive"        # adaptive | no_transfer | full_transfer | mfea | improved
    sbx_variant: "authors"     # authors | textbook
    init_weight_scale: 0.1     # initial weights in +-this; <= 0: genes over the whole box
    shared_layers: -1          # phi_sh; -1: every layer position
    activation: "tanh"         # tanh | relu
    early_success_bonus: -1.0  # < 0: off; else end on success, add this per step not run
    output_dir: "runs/ros"
    checkpoint_every: 10
    resume: false
    lease_size: 8              # most individuals per lease (smaller as the queue drains)
    leases_per_evaluator: 2    # leases in flight per evaluator
    lease_timeout_s: 120.0     # a lease not answered in this time goes back to the queue
    evaluator_timeout_s: 5.0   # an evaluator without heartbeat this long is considered gone
    linger_s: 2.0              # stay up this long after the run, serving latched topics
evaluator:
  ros__parameters:
    evaluator_id: ""           # empty: <hostname>-<pid>
    heartbeat_period_s: 0.5
    fast_env: true             # false: step stock Metaworld (same results, slower)
policy_server:
  ros__parameters:
    namespace: "/amfea/policy"
arm_sim:
  ros__parameters:
    task: "reach-v3"
    seed: 0                    # the evolver's seed: fixed goals derive from it
    steps: 150
    episodes: 0                # 0: run episodes forever
    observation_topic: ""      # empty: /amfea/policy/<task>/observation
    action_topic: ""           # empty: /amfea/policy/<task>/action
    resend_period_s: 0.5
