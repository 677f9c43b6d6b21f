"""Coordinator role: hosts the Zenoh router, starts and supervises the workers, drives exploitation."""
