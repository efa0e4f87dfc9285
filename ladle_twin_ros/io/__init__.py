"""Bag reading and writing, and bridges to plant systems."""
