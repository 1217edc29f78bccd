"""The paper's published figures (Yue et al., Aerospace 2023, Table 3 and Section 4)."""

PAPER_BASELINE = {
    'max_long_side_m': 16.3,
    'max_short_side_m': 7.5,
    'max_area_m2': 122.3,
    'deployment_distance_m': 42.8,
    'time_of_max_area_s': 1.8,
    'shape_preserving_m': (38.5, 48.9),
    'min_area_after_max_m2': 1.5,
    'peak_tension_n': {'main': 2.6, 'side': 1.6, 'towing': 4.5},
}

# Tolerances the reproduction is held to (solver-core acceptance).
TOLERANCE = {
    'max_long_side_m': 0.5,
    'max_short_side_m': 0.4,
    'max_area_m2': 6.0,
    'deployment_distance_m': 2.5,
    'shape_preserving_m': 2.5,
}
