"""Batched closed loops: many REMUS vehicles in one MuJoCo model (:mod:`auvsim.batch.vehicle`)."""
