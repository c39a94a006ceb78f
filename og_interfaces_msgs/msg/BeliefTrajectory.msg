# A planned belief trajectory: the nominal path x^p_{0:K}, its controls
# u^p_{0:K-1} and the planned posterior covariances P+_{0:K}: the Riccati
# recursion linearized at the nominal path (paper eq. riccati) for "tlqg", "og",
# "sfim" and "initial"; the covariances the plan promises (eqs. LA-1..LA-7 of
# docs/LINEARIZATION_AWARE.md) for "lin_aware".

# Time the plan was made, frame "map".
std_msgs/Header header

# The problem this trajectory solves (with every default filled in).
PlanningProblem problem

# Objective the plan optimizes: "tlqg", "og", "sfim", "lin_aware" or "initial"
# (the initial guess, evaluated without optimization).
string objective

# Gramian measure for "og" / "sfim" (see Plan.srv); empty otherwise.
string og_measure

# State dimension n and control dimension m.
uint32 state_dim
uint32 control_dim

# K + 1 planned beliefs: mean x^p_t and covariance P+_t, t = 0..K.
BeliefState[] beliefs

# K planned controls u^p_t, t = 0..K-1 (K x m, row-major).
float64[] controls

# "ekf", "iekf" or "slr": the filter the planned covariances assume ("slr", the
# statistically linearized update, for "lin_aware"; "ekf" for the other
# objectives). The tracker's filter "auto" executes the plan with it; empty
# means "ekf".
string filter

# Identity of the plan. plan_id names a plan and every replan of it (the planner
# gives a fresh id to a request that names none); revision 0 is the plan made from
# the start belief, revision r >= 1 its r-th replan, made from the live belief at
# execution step start_step (t = 0 of this trajectory is that step of the
# execution; 0 for revision 0). Empty plan_id: a trajectory from a bag recorded
# before these fields existed.
string plan_id
uint32 revision
uint32 start_step
