# An event of one execution of a plan by the tracker, published on
# "execution_events" (reliable, volatile, keep last 100) and recorded: it ties the
# executed beliefs of a bag to the plan (plan_id, revision) they followed.

# Time of the event, frame "map".
std_msgs/Header header

# The execution: the Execute action goal's id (32 lowercase hex digits), one per goal.
string execution_id

# The plan followed from `step` on (BeliefTrajectory.plan_id / revision).
string plan_id
uint32 revision

# Execution step of the event (0 at "started"; the step a replan starts at).
uint32 step

# "started", "replanned", "replan_failed", "succeeded", "failed", "aborted" or "canceled".
string event

# Details: why a replan happened / failed, why the execution failed (bounded text).
string message
