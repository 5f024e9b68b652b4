# Non-template code shared by the simulator and the firmware: control allocation, the cascade flight loop.
