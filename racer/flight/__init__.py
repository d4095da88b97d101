"""Flight: the messages between modules, the lockstep runner and the flight log."""
