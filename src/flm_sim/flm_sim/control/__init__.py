"""Closed-loop vibration control at run time: the LQG step and its watchdogs (pure), and the
``vibration_controller`` node that runs them on the rig's topics."""
