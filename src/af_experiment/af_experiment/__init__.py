"""The experiment of the thesis on top of the other packages: profiles, plans, stages, running them, the report."""
