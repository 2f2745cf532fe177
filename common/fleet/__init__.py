"""A fleet: several stations (fixed arms) and mobile bases, a queue of hand-overs, who
meets whom (:mod:`common.fleet.allocate`), each pair the single-pair scheme in its arm's
frame (:mod:`common.fleet.pairs`)."""
