"""Reusable pybullet pieces for the simulation scenes: world, table, blocks, rest detection,
height field and screenshots. Units are SI (metres, kilograms, seconds); quaternions are
``(x, y, z, w)`` as pybullet uses them.
"""
