"""The job: its plan (every file, the guard, the estimates), its run (the steps in order), its report; the
warm session and publishing. Above the composition and the stage, below the hosts."""
