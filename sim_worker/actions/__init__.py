"""Controllers of information-gathering manual actions (the arm acting on the object)."""
