# One executed step, as recorded for training the MDEs.
std_msgs/Header header
string episode_id
uint32 step
string task
WorldState state
SkillCall skill
WorldState next_state              # observed after execution
string model                       # the model the planner used for this step
WorldState predicted_next_state
bool skill_succeeded
