"""Analysis of trajectories: particle stresslet and rheology, orbit kinematics and periods, orbit classes."""

from ._kinematics import (
    aspect_ratio_from_period as aspect_ratio_from_period,
    cox_aspect_ratio as cox_aspect_ratio,
    crossing_times as crossing_times,
    free_drain_aspect_ratio as free_drain_aspect_ratio,
    free_drain_tumbling_viscosity as free_drain_tumbling_viscosity,
    jeffery_period as jeffery_period,
    orbit_constant as orbit_constant,
    period_average as period_average,
    period_average_from as period_average_from,
    rotation_angle as rotation_angle,
    rotation_period as rotation_period,
)
from ._orbit_class import (
    ORBIT_CLASSES as ORBIT_CLASSES,
    classify_measures as classify_measures,
    classify_orbit as classify_orbit,
    shape_measures as shape_measures,
)
from ._rigid_orbit import rigid_in_plane_orbit as rigid_in_plane_orbit
from ._shapes import end_to_end_distance as end_to_end_distance, mean_curvature as mean_curvature
from ._stress import (
    intrinsic_quantities as intrinsic_quantities,
    particle_stresslet as particle_stresslet,
    stresslet_series as stresslet_series,
    trajectory_rheology as trajectory_rheology,
)
