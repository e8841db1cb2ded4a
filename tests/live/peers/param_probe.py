"""Peer process: describes the live node's parameters and tries to change one.

Usage: param_probe.py NODE TIMEOUT_S NAME...
Prints one JSON object: {"descriptors": [{name, read_only, description}...],
"set_port": {successful, reason}}.
"""

import json
import sys

import rclpy
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, SetParameters


def main() -> int:
    target, timeout, names = sys.argv[1], float(sys.argv[2]), sys.argv[3:]
    with rclpy.init():
        node = rclpy.create_node("live_param_probe")
        describe = node.create_client(DescribeParameters, f"{target}/describe_parameters")
        setter = node.create_client(SetParameters, f"{target}/set_parameters")
        if not (describe.wait_for_service(timeout_sec=timeout)
                and setter.wait_for_service(timeout_sec=timeout)):
            print(f"no parameter services on {target}", file=sys.stderr)
            return 2

        def call(client, request):
            future = client.call_async(request)
            rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
            return future.result()

        got = call(describe, DescribeParameters.Request(names=names))
        value = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=9000)
        res = call(setter, SetParameters.Request(parameters=[Parameter(name="port", value=value)]))
        print(json.dumps({
            "descriptors": [{"name": d.name, "read_only": d.read_only,
                             "description": d.description} for d in got.descriptors],
            "set_port": {"successful": res.results[0].successful,
                         "reason": res.results[0].reason},
        }), flush=True)
        node.destroy_node()
    return 0


if __name__ == "__main__":
    sys.exit(main())
