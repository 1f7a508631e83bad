<?xml version="1.0" encoding="UTF-8"?>
<!-- Only used by scripts/cluster.sh to fetch Apache Cassandra's server jars from Maven Central
     (mvn dependency:copy-dependencies). Nothing is built from it. -->
<project xmlns="http://maven.apache.org/POM/4.0.0"
         xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
         xsi:schemaLocation="http://maven.apache.org/POM/4.0.0 http://maven.apache.org/xsd/maven-4.0.0.xsd">
  <modelVersion>4.0.0</modelVersion>
  <groupId>cpmem.dev</groupId>
  <artifactId>cpmem-cassandra-node</artifactId>
  <version>5.0.9</version>
  <packaging>pom</packaging>

  <properties>
    <cassandra.version>5.0.9</cassandra.version>
    <project.build.sourceEncoding>UTF-8</project.build.sourceEncoding>
  </properties>

  <dependencies>
    <!-- The server (CassandraDaemon) and nodetool (org.apache.cassandra.tools.NodeTool). -->
    <dependency>
      <groupId>org.apache.cassandra</groupId>
      <artifactId>cassandra-all</artifactId>
      <version>${cassandra.version}</version>
    </dependency>
  </dependencies>

  <build>
    <plugins>
      <plugin>
        <groupId>org.apache.maven.plugins</groupId>
        <artifactId>maven-dependency-plugin</artifactId>
        <version>3.6.1</version>
      </plugin>
    </plugins>
  </build>
</project>
