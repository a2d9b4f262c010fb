"""The science of ActivePusher: pure Python, torch, MuJoCo and OMPL. Never imports ray or mlflow."""
