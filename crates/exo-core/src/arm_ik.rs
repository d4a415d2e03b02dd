//! Closed-form inverse kinematics of the 4-DoF upper-limb exoskeleton (eqs 1-7 of
//! `upper-limb-extended-fuzzy.md`).
