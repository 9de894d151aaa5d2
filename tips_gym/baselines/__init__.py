"""The paper's comparisons: tele-operation, behavioural cloning and GAIL."""
