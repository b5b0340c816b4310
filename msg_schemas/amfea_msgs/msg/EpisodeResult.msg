# Every finished episode of the simulated arm, however it was commanded (amfea/arm/episodes).
std_msgs/Header header           # stamp: the episode's end; frame_id: world
uint32 episode                   # counts from 0 for the arm's life
string task
geometry_msgs/Point goal         # frame world, metres
bool success
float64 episode_return
uint32 steps
string commanded_by              # action | drawn (an action's empty target) | topic | start (the run's goal) | repeat (the last goal again)
