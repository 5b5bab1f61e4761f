"""Signal names shared by the FMUs, the SSP wiring, the master, the KPIs and the plots.

They are the FMUs' interface contract: a variable `<quantity>_<wheel>` exists once per
wheel, in the order below (front left, front right, rear left, rear right).
"""

from __future__ import annotations

WHEELS = ("fl", "fr", "rl", "rr")

# plant -> controller: wheel speeds, longitudinal acceleration, caliper pressures
SENSOR_SIGNALS = [f"omega_{w}" for w in WHEELS] + ["a_x"] + [f"p_{w}" for w in WHEELS]
# plant -> controller when the controller has these inputs (the IMU, for braking in a turn)
IMU_SIGNALS = ["yaw_rate", "a_y"]
# controller -> plant: the modulator valve commands
COMMAND_SIGNALS = [f"u_valve_{w}" for w in WHEELS]
# driver -> the components each command goes to
DRIVER_SIGNALS = {"p_master": ("plant", "abs"), "steer": ("plant", "abs"), "T_drive_rl": ("plant",),
                  "T_drive_rr": ("plant",)}
# plant -> driver: the driver's view of the car
PLANT_TO_DRIVER = ("x", "y", "psi", "v_x", "s")
