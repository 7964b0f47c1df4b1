"""THOR flight control laws: yaw-rate PI lock, collective, cyclic (electronic swashplate), FT-a cascade, cruise."""
