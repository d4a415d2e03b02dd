//! Denavit-Hartenberg chains (Sec. 2.2 of `upper-limb-extended-fuzzy.md`).
