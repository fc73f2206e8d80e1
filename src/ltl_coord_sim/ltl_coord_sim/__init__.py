"""ltl-coord simulator: uncertain 2nd-order dynamics, integration, invariant monitors."""
