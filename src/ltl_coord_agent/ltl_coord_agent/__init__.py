"""ltl-coord agent: plan synthesis (LTL), control law and hybrid switching."""
