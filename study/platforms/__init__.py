"""Crowd platforms: typed ``[platforms.*]`` settings, MTurk (boto3) and Prolific (URL and codes, its
REST API); the commands live in ``cli``."""
