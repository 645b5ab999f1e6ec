// Reference runner for the scripting conformance tests (not part of staxbt): ticks a tree of
// BT.CPP built-in nodes with tickExactlyOnce() until it stops RUNNING, then prints the root status,
// the tick count and the named root-blackboard entries as JSON. See expected.py.
#include <filesystem>
#include "behaviortree_cpp/bt_factory.h"
#include <iostream>
using namespace BT;
int main(int argc, char** argv) {
  if (argc < 2) { std::cerr << "usage: btrun FILE [max_ticks] [keys...]\n"; return 2; }
  int max_ticks = argc > 2 ? std::stoi(argv[2]) : 100;
  BehaviorTreeFactory factory;
  factory.registerScriptingEnums<NodeStatus>();
  try {
    auto tree = factory.createTreeFromFile(std::filesystem::absolute(argv[1]));
    NodeStatus status = NodeStatus::IDLE;
    int ticks = 0;
    do { status = tree.tickExactlyOnce(); ticks++; } while (status == NodeStatus::RUNNING && ticks < max_ticks);
    std::cout << "{\"status\": \"" << toStr(status) << "\", \"ticks\": " << ticks;
    auto bb = tree.rootBlackboard();
    for (int i = 3; i < argc; i++) {
      auto e = bb->getAnyLocked(argv[i]);
      std::cout << ", \"" << argv[i] << "\": ";
      if (!e || e->empty()) std::cout << "null";
      else if (e->isString()) std::cout << "\"" << e->cast<std::string>() << "\"";
      else if (e->isIntegral()) std::cout << e->cast<int64_t>();
      else std::cout << e->cast<double>();
    }
    std::cout << "}\n";
  } catch (std::exception& ex) { std::cout << "{\"error\": \"" << ex.what() << "\"}\n"; return 1; }
}
