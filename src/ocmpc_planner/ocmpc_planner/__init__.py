"""ocmpc_planner: predicting and deciding. Importing the package pulls in neither rclpy nor
torch.
"""
