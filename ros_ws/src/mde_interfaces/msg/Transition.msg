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
# The planner's monitoring of the step (NaN where it was not monitored, e.g. a direct collection):
# d between predicted_next_state and next_state (the MDE's label for this model), the MDE's d_hat
# when the step was planned, and whether the MDE underestimated it (d > d_hat: the data the MDE
# most needs; `./mde train` reports them).
float64 observed_deviation
float64 estimated_deviation
bool mde_underestimated
