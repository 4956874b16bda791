"""Simulated CANopen devices for work without hardware.

``SimulatedDrive`` is a CiA 402 drive (CiA 301 SDO server, NMT, heartbeat, PDO, EMCY, LSS);
``SimulatedRobot`` runs three of them on one bus.
"""
from .drive import (FAULT, OPERATION_ENABLED, QUICK_STOP_ACTIVE, READY_TO_SWITCH_ON, SWITCH_ON_DISABLED,
                    SWITCHED_ON, SimulatedDrive, SimulatedRobot, drive_object_dictionary)
from .node import SdoAbort, SimulatedNode

__all__ = ["SimulatedDrive", "SimulatedRobot", "SimulatedNode", "SdoAbort", "drive_object_dictionary",
           "SWITCH_ON_DISABLED", "READY_TO_SWITCH_ON", "SWITCHED_ON", "OPERATION_ENABLED",
           "QUICK_STOP_ACTIVE", "FAULT"]
