"""hybrid_planner: flyable UAV tracks through threat zones.

Scenario -> cost model -> global search (Gradient PSO, PSO, GA) -> convex stage (cvxpy/Clarabel)
-> NLP stage (CasADi/Ipopt) -> independent audit -> report. Heavy backends are imported only
by the module that needs them, so `import hybrid_planner` stays light.
"""

__version__ = "0.1.0"
