"""Dogfight (JSBSim) and MuJoCo task helpers; importing registers ``pdo/Dogfight-v0``."""
