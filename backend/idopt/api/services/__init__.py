"""Services behind the routes: runs and their workers, alarms, scenarios, stream fan-out."""
