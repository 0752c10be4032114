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
# Emulation only (empty object lists elsewhere): the emulator's true states before and after the
# step, so that labels from perceived and from true states can be compared.
WorldState true_state
WorldState true_next_state
