"""B REMUS vehicles in one MuJoCo model: :class:`auvsim.remus.batch_vehicle.BatchVehicle`.

The batched plant is a vehicle model and lives with the others in :mod:`auvsim.remus` (the environments and the
batched runner both use it); this path keeps working.
"""

from auvsim.remus.batch_vehicle import ACC_GUARD, BatchVehicle

__all__ = ["ACC_GUARD", "BatchVehicle"]
