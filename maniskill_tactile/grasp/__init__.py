"""Grasp planning (analytic, GG-CNN) and the scripted grasp episode."""

from maniskill_tactile.grasp.planner import AnalyticPlanner, Grasp, GraspPerturbation, GraspPlanner

__all__ = ["AnalyticPlanner", "Grasp", "GraspPerturbation", "GraspPlanner"]
