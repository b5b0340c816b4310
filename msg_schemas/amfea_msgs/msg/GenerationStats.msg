# Statistics of one generation (/amfea/generation_stats, latched), one message per logged generation.
# Numeric fields and arrays only, so rqt_plot and PlotJuggler plot them as they are (e.g. /amfea/generation_stats/
# held_out_success, .../best_success[3]); header.stamp is when the generation was logged.
std_msgs/Header header
string run_id
uint32 generation
string[] tasks
float64[] best_fitness          # per task: fitness of its best individual (training goals)
float64[] median_fitness        # per task: median fitness of its population
float32[] best_success          # per task: success of its best individual (training goals)
float32 training_success        # mean of best_success
float32 held_out_success        # mean over tasks, Metaworld's own evaluation; NaN where this generation measured none
float32[] held_out_success_per_task  # empty where this generation measured none
uint32 held_out_episodes        # episodes per task of that evaluation (0: none)
uint64 evaluations              # individuals evaluated this generation
uint64 env_steps                # env steps this generation (training)
uint64 env_steps_total          # env steps since the start of the run (training)
float64 env_steps_per_s
float64 train_time              # s: operators, selection, RMP update
float64 eval_time               # s: evaluating the generation
uint32 evaluators
uint64 reassigned               # individuals re-leased after a timeout or a departed evaluator, so far
uint64 rejected                 # replies and heartbeats refused, so far
