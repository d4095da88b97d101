"""The simulated Racer AI: vehicle parameters, the native lockstep simulator, the referee."""
